"""Start a texture field from the colours a mesh file already has (texture or vertex colours)."""

from __future__ import annotations

import copy
from collections.abc import Callable

import torch
import torch.nn.functional as F

from .hashgrid import ALBEDO_RANGE
from .mesh import Mesh
from .sampling import SurfaceSampler


def has_colours(mesh: Mesh) -> bool:
    """Whether ``mesh`` carries a base-colour texture (with UVs) or vertex colours."""
    return (mesh.texture is not None and mesh.v_uv is not None) or mesh.v_color is not None


def surface_colours(mesh: Mesh, face: torch.Tensor, bary: torch.Tensor) -> torch.Tensor:
    """(n, 3) linear colours of the file at surface samples: texture lookup (bilinear, glTF UVs)
    when the mesh has a texture, else interpolated vertex colours; on the device of ``bary``.

    Raises:
        ValueError: the mesh has neither.
    """
    device = bary.device

    def table(x) -> torch.Tensor:
        return torch.from_numpy(x).to(device)

    t_pos_idx = table(mesh.t_pos_idx)[face]
    if mesh.texture is not None and mesh.v_uv is not None:
        uv = torch.einsum("nk,nkc->nc", bary, table(mesh.v_uv).float()[t_pos_idx])
        tex = table(mesh.texture).permute(2, 0, 1)[None]
        grid = (uv * 2 - 1)[None, :, None, :]  # grid_sample: -1 = left/top edge
        sampled = F.grid_sample(tex, grid, mode="bilinear", padding_mode="border", align_corners=False)
        return sampled[0, :, :, 0].T
    if mesh.v_color is not None:
        return torch.einsum("nk,nkc->nc", bary, table(mesh.v_color).float()[t_pos_idx])
    raise ValueError("the mesh has no texture or vertex colours to start from")


def fit_albedo(
    field: torch.nn.Module,
    mesh: Mesh,
    steps: int = 200,
    points: int = 65536,
    lr: float = 0.01,
    seed: int = 0,
    on_step: Callable[[int, int], None] | None = None,
    device: torch.device | str = "cpu",
) -> tuple[torch.nn.Module, float]:
    """Train a copy of ``field`` on ``device`` so its albedo matches the file's colours on the surface.

    Only albedo is supervised (roughness, metallic and bump share the grid and MLP, so they drift
    from their initial values; stage 2 sets them). Target colours are clamped to the field's
    albedo range [0.03, 0.8]. Samples are drawn from a CPU generator (:mod:`flashtex.draws`).

    Returns:
        The fitted copy (on ``device``) and the final mean squared albedo error.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1. Got {steps}")
    fitted = copy.deepcopy(field).to(device)
    sampler = SurfaceSampler(
        torch.from_numpy(mesh.v_pos).to(device), torch.from_numpy(mesh.t_pos_idx).to(device)
    )
    gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(fitted.parameters(), lr=lr, betas=(0.9, 0.99), eps=1e-15)
    for step in range(steps):
        face, bary = sampler.sample(points, gen)
        target = surface_colours(mesh, face, bary).clamp(*ALBEDO_RANGE)
        loss = ((fitted(sampler.points(face, bary))["albedo"] - target) ** 2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if on_step is not None:
            on_step(step + 1, steps)
    return fitted, float(loss.detach())
