"""Analytic material fields: test patterns with known values at every point.

They serve as ground truth in tests and benchmarks and let an artist check a UV bake before a
trained texture exists.
"""

from __future__ import annotations

import math

import torch

from ..core.checks import check_choice

PATTERNS = ("position", "checker", "stripes")


class ProceduralField:
    """A material field given by a closed-form function of the position.

    Args:
        pattern: ``"position"`` (albedo = 0.5 + 0.5 p, smooth), ``"checker"`` (3D checker of
            two colours, cell size ``1 / frequency``) or ``"stripes"`` (sine bands along y).
        frequency: cells or bands per unit length, > 0.
        roughness, metallic: constant values in [0, 1] (``"checker"`` alternates metallic
            between 0 and ``metallic``).
        bump: tilt of the tangent-space normal, 0 = flat; the tilt varies as a sine of x.

    Example:
        >>> f = ProceduralField("position")
        >>> f(torch.zeros(2, 3))["albedo"]
        tensor([[0.5000, 0.5000, 0.5000],
                [0.5000, 0.5000, 0.5000]])
    """

    def __init__(
        self,
        pattern: str = "position",
        frequency: float = 4.0,
        roughness: float = 0.5,
        metallic: float = 0.0,
        bump: float = 0.0,
    ) -> None:
        check_choice("pattern", pattern, PATTERNS)
        if not frequency > 0:
            raise ValueError(f"frequency must be > 0. Got {frequency}")
        self.pattern = pattern
        self.frequency = float(frequency)
        self.roughness = float(roughness)
        self.metallic = float(metallic)
        self.bump = float(bump)

    def __call__(self, points: torch.Tensor) -> dict[str, torch.Tensor]:
        p = points.float()
        n = p.shape[0]
        ones = torch.ones(n, 1, dtype=p.dtype, device=p.device)
        metallic = self.metallic * ones
        if self.pattern == "position":
            albedo = (0.5 + 0.5 * p).clamp(0.0, 1.0)
        elif self.pattern == "checker":
            cell = torch.floor(p * self.frequency).sum(dim=1, keepdim=True).remainder(2.0)
            albedo = cell * p.new_tensor([0.8, 0.1, 0.1]) + (1 - cell) * p.new_tensor([0.9, 0.9, 0.8])
            metallic = cell * self.metallic
        else:
            band = 0.5 + 0.5 * torch.sin(2 * math.pi * self.frequency * p[:, 1:2])
            albedo = band * p.new_tensor([0.2, 0.4, 0.8]) + (1 - band) * p.new_tensor([0.9, 0.7, 0.2])
        tilt = self.bump * torch.sin(2 * math.pi * self.frequency * p[:, 0:1])
        normal = torch.cat([tilt, torch.zeros_like(tilt), torch.ones_like(tilt)], dim=1)
        normal = normal / normal.norm(dim=1, keepdim=True)
        return {
            "albedo": albedo,
            "roughness": self.roughness * ones,
            "metallic": metallic,
            "normal": normal,
        }
