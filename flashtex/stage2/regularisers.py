"""The albedo smoothness regulariser of the official FlashTex code."""

from __future__ import annotations

import torch

from ..mesh.surface_points import SurfaceSampler
from ..render.gbuffer import RenderMesh
from .config import OptimizeConfig
from .context import StepContext, surface_neighbours


class AlbedoSmoothnessTerm:
    """weight * mean |albedo(p) - albedo(p + delta)|^2 at random surface points, delta ~
    N(0, reg_offset^2) per axis (the official code's smoothness regulariser; the points are the
    step's shared ones, :func:`~flashtex.stage2.context.surface_neighbours`). ``weight`` is the
    paper's lambda_reg; 0 skips the term."""

    name = "reg"
    kind = "reg"

    def __init__(self, mesh: RenderMesh, weight: float = OptimizeConfig().lambda_reg) -> None:
        self.sampler = SurfaceSampler(mesh.v_pos, mesh.t_pos_idx)
        self.weight = float(weight)

    def __call__(self, ctx: StepContext) -> torch.Tensor | None:
        if self.weight <= 0:
            return None
        at_p, at_q = surface_neighbours(ctx, self.sampler)
        return self.weight * ((at_p["albedo"] - at_q["albedo"]) ** 2).sum(-1).mean()
