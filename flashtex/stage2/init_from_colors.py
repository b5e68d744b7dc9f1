"""Start a texture field from the colours a mesh file already has (texture or vertex colours)."""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F

from ..mesh.surface_points import SurfaceSampler
from ..mesh.triangle_mesh import Mesh
from ..render.gbuffer import RenderMesh
from ..texture.ranges import ranges_of
from .config import OptimizeConfig
from .context import StepContext
from .loop import optimize_field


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


class AlbedoFitTerm:
    """mean |albedo(p) - colour(p)|^2 at ``points`` random surface points p per step, ``colour``
    the file's colours (:func:`surface_colours`) clamped to the field's albedo range
    (:func:`flashtex.texture.ranges.ranges_of`: [0.03, 0.8] for the paper's, [0, 1] for glTF's).

    A loss term for :func:`flashtex.stage2.loop.optimize_field` (kind ``"recon"``); the points are
    drawn from the run's CPU generator.

    Args:
        mesh: the mesh whose texture or vertex colours are the target.
        points: surface samples per step.
    """

    name = "albedo_fit"
    kind = "recon"

    def __init__(self, mesh: Mesh, points: int) -> None:
        self.mesh = mesh
        self.points = points
        self._sampler: SurfaceSampler | None = None

    def __call__(self, ctx: StepContext) -> torch.Tensor:
        if self._sampler is None or self._sampler.v_pos.device != ctx.mesh.device:
            self._sampler = SurfaceSampler(ctx.mesh.v_pos, ctx.mesh.t_pos_idx)
        face, bary = self._sampler.sample(self.points, ctx.generator)
        target = surface_colours(self.mesh, face, bary).clamp(*ranges_of(ctx.field).albedo)
        return ((ctx.field(self._sampler.points(face, bary))["albedo"] - target) ** 2).mean()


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
    albedo range (:func:`flashtex.texture.ranges.ranges_of`). It is
    :func:`flashtex.stage2.loop.optimize_field` with the one term :class:`AlbedoFitTerm`; samples
    are drawn from its CPU generator (:mod:`flashtex.core.draws`).

    Args:
        field: the field to start from (not changed).
        mesh: a mesh with a texture (and UVs) or vertex colours.
        steps: Adam steps, >= 1; points: surface samples per step; lr: Adam's learning rate.
        seed: seeds the samples. on_step: called with (step, steps) after each step.
        device: where the fit runs.

    Returns:
        The fitted copy (on ``device``) and the final mean squared albedo error.

    Raises:
        ValueError: ``steps`` < 1, or the mesh has no texture or vertex colours.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1. Got {steps}")
    config = OptimizeConfig(iterations=steps, lr=lr, seed=seed)
    term = AlbedoFitTerm(mesh, points)
    report = None if on_step is None else (lambda step, total, _losses: on_step(step, total))
    result = optimize_field(field, RenderMesh.from_mesh(mesh, device), [term], config, on_step=report)
    return result.field, result.losses[-1][term.name]
