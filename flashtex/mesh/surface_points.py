"""Uniform random points on a triangle mesh's surface."""

from __future__ import annotations

import torch

from ..core.checks import check_shape


class SurfaceSampler:
    """Area-weighted uniform sampling of surface points.

    The draws come from a CPU generator (:mod:`flashtex.core.draws`); faces and barycentrics are then
    moved to the mesh's device, where the points are made.

    Args:
        v_pos: (V, 3) float positions; t_pos_idx: (F, 3) int64 triangles, on one device.

    Example:
        >>> s = SurfaceSampler(torch.eye(3), torch.tensor([[0, 1, 2]]))
        >>> face, bary = s.sample(4, torch.Generator().manual_seed(0))
        >>> bool(torch.allclose(bary.sum(1), torch.ones(4)))
        True
    """

    def __init__(self, v_pos: torch.Tensor, t_pos_idx: torch.Tensor) -> None:
        check_shape("v_pos", v_pos, ("V", 3))
        check_shape("t_pos_idx", t_pos_idx, ("F", 3))
        self.v_pos, self.t_pos_idx = v_pos.float(), t_pos_idx
        tri = self.v_pos[t_pos_idx]
        area = torch.linalg.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], dim=-1).norm(dim=-1)
        if not float(area.sum()) > 0:
            raise ValueError("the mesh has zero surface area")
        self.weights = (area / area.sum()).cpu()  # (F,) on the CPU, beside the generator

    def sample(self, n: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """(n,) int64 faces and (n, 3) float32 barycentrics, uniform over the surface, on the
        mesh's device; ``generator`` is a CPU generator."""
        face = torch.multinomial(self.weights, n, replacement=True, generator=generator)
        u = torch.rand(n, 2, generator=generator, device="cpu")
        flip = u.sum(1) > 1
        u[flip] = 1 - u[flip]  # fold the unit square onto the triangle
        bary = torch.stack([1 - u[:, 0] - u[:, 1], u[:, 0], u[:, 1]], dim=1)
        device = self.v_pos.device
        return face.to(device), bary.to(device)

    def points(self, face: torch.Tensor, bary: torch.Tensor) -> torch.Tensor:
        """(n, 3) positions of the sampled points."""
        return torch.einsum("nk,nkc->nc", bary, self.v_pos[self.t_pos_idx[face]])
