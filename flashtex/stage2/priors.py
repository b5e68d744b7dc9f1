"""Priors for what one light cannot decide: the loss terms that make materials separate.

Under a single environment light, a darker albedo with a little metal and more roughness can
render like the true dielectric; reconstruction alone drifts into such mixtures (metallic
0.1-0.25 on a purely dielectric asset, roughness biased up, a speckled bump on a smooth one).
Each term here is a :class:`flashtex.stage2.context.LossTerm` to run as kind ``"reg"`` (every step;
:func:`prior_terms` gives all three). In a run they are evaluated on the step's
random surface points that the albedo regulariser draws too
(:func:`flashtex.stage2.context.surface_neighbours`: one field call for all of them); on their own
(``loss``) on points they draw from the generator given:

* :class:`MetallicBinaryTerm`: ``w * mean(u (1 - u))`` with ``u`` the metallic rescaled from the
  field's metallic range to [0, 1] (:func:`flashtex.texture.ranges.ranges_of`): 0 at either end
  of the range, largest in its middle, so metallic goes to one end unless the references need a
  mix (real materials are metal or not).
* :class:`RoughnessSmoothnessTerm`: ``w * mean |r(p) - r(p + delta)|^2``, delta ~ N(0, s^2)
  per axis: roughness varies slowly over a surface.
* :class:`BumpTerm`: ``w * mean |n_ts - (0, 0, 1)|^2``: the tangent-space normal stays flat
  where the references do not ask for relief.

Fields follow :mod:`flashtex.texture.field`: ``metallic`` and ``roughness`` (P, 1) in [0, 1],
``normal`` (P, 3) unit tangent-space normals, (0, 0, 1) flat.
"""

from __future__ import annotations

import torch

from ..core import draws
from ..mesh.surface_points import SurfaceSampler
from ..render.gbuffer import RenderMesh
from ..texture.ranges import GLTF_RANGES, ranges_of
from .context import surface_neighbours

PRIOR_POINTS = 8192
SMOOTHNESS_OFFSET = 0.01


class _PriorTerm:
    """A weighted prior on the field at random surface points; subclasses give ``value``.

    In a run (``__call__``) it reads the step's shared points; on its own (``loss``) it draws
    ``points`` (P, 3) points on the mesh from the generator given, on the mesh's device.
    """

    name: str
    kind = "reg"

    def __init__(self, mesh: RenderMesh, weight: float, points: int = PRIOR_POINTS) -> None:
        if points < 1:
            raise ValueError(f"points must be >= 1. Got {points}")
        self.sampler, self.points = SurfaceSampler(mesh.v_pos, mesh.t_pos_idx), points
        self.weight = float(weight)

    def draw(self, generator: torch.Generator) -> torch.Tensor:
        return self.sampler.points(*self.sampler.sample(self.points, generator))

    def loss(self, field, generator: torch.Generator) -> torch.Tensor:
        return self.value(field(self.draw(generator)))

    def value(self, at_p: dict, at_q: dict | None = None) -> torch.Tensor:
        raise NotImplementedError

    def __call__(self, ctx) -> torch.Tensor | None:
        return None if self.weight <= 0 else self.value(*surface_neighbours(ctx, self.sampler))


class MetallicBinaryTerm(_PriorTerm):
    """``weight * mean(u (1 - u))``, ``u = (m - low) / (high - low)`` in the field's metallic range,
    over random surface points (None when ``weight`` is 0). With the paper's range [0, 0.9] its
    ends are 0 and 0.9, the most metal such a field can be; with glTF's, 0 and 1.

    Example:
        >>> from flashtex.texture.procedural import ProceduralField
        >>> from flashtex.render.gbuffer import RenderMesh
        >>> import numpy as np
        >>> tri = RenderMesh(torch.tensor([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), torch.tensor([[0, 1, 2]]),
        ...                  torch.tensor([[0.0, 0, 1]] * 3))
        >>> term = MetallicBinaryTerm(tri, weight=1.0, points=16)
        >>> float(term.loss(ProceduralField(metallic=0.5), torch.Generator().manual_seed(0)))
        0.25
    """

    name = "metallic_binary"
    metallic_range = GLTF_RANGES.metallic

    def __call__(self, ctx) -> torch.Tensor | None:
        self.metallic_range = ranges_of(ctx.field).metallic
        return super().__call__(ctx)

    def loss(self, field, generator: torch.Generator) -> torch.Tensor:
        self.metallic_range = ranges_of(field).metallic
        return super().loss(field, generator)

    def value(self, at_p: dict, at_q: dict | None = None) -> torch.Tensor:
        low, high = self.metallic_range
        u = (at_p["metallic"] - low) / (high - low)
        return self.weight * (u * (1.0 - u)).mean()


class RoughnessSmoothnessTerm(_PriorTerm):
    """``weight * mean |r(p) - r(p + delta)|^2``, delta ~ N(0, ``offset``^2) per axis."""

    name = "roughness_smooth"

    def __init__(
        self, mesh: RenderMesh, weight: float, points: int = PRIOR_POINTS, offset: float = SMOOTHNESS_OFFSET
    ) -> None:
        super().__init__(mesh, weight, points)
        self.offset = float(offset)

    def loss(self, field, generator: torch.Generator) -> torch.Tensor:
        p = self.draw(generator)
        q = p + draws.normal(p.shape, generator, p.device) * self.offset
        a, b = field(torch.cat([p, q]))["roughness"].chunk(2)
        return self.value({"roughness": a}, {"roughness": b})

    def value(self, at_p: dict, at_q: dict | None = None) -> torch.Tensor:
        # In a run the neighbours are the step's shared ones, at the config's reg_offset.
        return self.weight * ((at_p["roughness"] - at_q["roughness"]) ** 2).mean()


class BumpTerm(_PriorTerm):
    """``weight * mean |n_ts - (0, 0, 1)|^2`` of the tangent-space normal at random points."""

    name = "bump"

    def value(self, at_p: dict, at_q: dict | None = None) -> torch.Tensor:
        n = at_p["normal"]
        flat = torch.zeros_like(n)
        flat[..., 2] = 1.0
        return self.weight * ((n - flat) ** 2).sum(-1).mean()


def prior_terms(
    mesh: RenderMesh, metallic_binary: float, roughness_smooth: float, bump: float
) -> list[_PriorTerm]:
    """The three terms with these weights, for :func:`~flashtex.stage2.loop.optimize_field`
    (all of kind ``"reg"``)."""
    terms = [
        MetallicBinaryTerm(mesh, metallic_binary),
        RoughnessSmoothnessTerm(mesh, roughness_smooth),
        BumpTerm(mesh, bump),
    ]
    return terms
