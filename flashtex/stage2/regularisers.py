"""The albedo smoothness regulariser of the official FlashTex code."""

from __future__ import annotations

import torch

from ..mesh.surface_points import SurfaceSampler
from ..render.gbuffer import RenderMesh
from .context import StepContext, surface_neighbours


class AlbedoSmoothnessTerm:
    """lambda_reg * mean |albedo(p) - albedo(p + delta)|^2 at random surface points, delta ~
    N(0, reg_offset^2) per axis (the official code's smoothness regulariser)."""

    name = "reg"
    kind = "reg"

    def __init__(self, mesh: RenderMesh) -> None:
        self.sampler = SurfaceSampler(mesh.v_pos, mesh.t_pos_idx)

    def __call__(self, ctx: StepContext) -> torch.Tensor | None:
        cfg = ctx.config
        if cfg.lambda_reg <= 0:
            return None
        at_p, at_q = surface_neighbours(ctx, self.sampler)
        return cfg.lambda_reg * ((at_p["albedo"] - at_q["albedo"]) ** 2).sum(-1).mean()
