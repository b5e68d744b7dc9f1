"""What a loss term sees at one step of :func:`flashtex.stage2.loop.optimize_field`, and the
field calls the step's terms share.

A step's terms run one after another on one :class:`StepContext`. Points several terms need
(the regularisers' random surface points, the fill's unseen points) are evaluated in one field
call per step, kept in the context's :class:`StepCache`: on a hash grid one call costs about as
much for 8k points as for 100k, because its backward clears and adds a gradient the size of the
whole table.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import torch

from ..core import draws
from ..mesh.surface_points import SurfaceSampler
from ..render.gbuffer import RenderMesh
from .config import OptimizeConfig
from .schedule import Schedule, TermKind

Outputs = dict[str, torch.Tensor]  # a field's outputs at P points, each (P, C)


@dataclass
class StepCache:
    """Field calls shared by the terms of one step.

    Attributes:
        requests: the (P, 3) points each term asked for before the step, by term name.
        answers: the field's outputs at those points, by term name, once evaluated.
        neighbours: the field at the step's random surface points and at their neighbours
            (:func:`surface_neighbours`), once drawn and evaluated.
    """

    requests: dict[str, torch.Tensor] = field(default_factory=dict)
    answers: dict[str, Outputs] = field(default_factory=dict)
    neighbours: tuple[Outputs, Outputs] | None = None

    def __bool__(self) -> bool:
        """True once anything was asked for or evaluated this step."""
        return bool(self.requests or self.answers or self.neighbours is not None)


@dataclass
class StepContext:
    """What a loss term sees at one step."""

    step: int
    field: torch.nn.Module
    mesh: RenderMesh
    config: OptimizeConfig
    generator: torch.Generator  # the run's CPU generator (flashtex.core.draws)
    schedule: Schedule | None = None
    cache: StepCache = field(default_factory=StepCache)


class LossTerm(Protocol):
    """One weighted loss; returns a scalar tensor (with gradient) or None to skip the step.

    ``kind`` tells the schedule when the term runs. A term may also have ``request(ctx) -> (P, 3)
    points or None``, called before the step's terms run: the field at those points comes with
    the step's shared field call, and the term reads it with :func:`requested`.
    """

    name: str
    kind: TermKind

    def __call__(self, ctx: StepContext) -> torch.Tensor | None: ...


def surface_neighbours(ctx: StepContext, sampler: SurfaceSampler) -> tuple[Outputs, Outputs]:
    """The field at this step's random surface points ``p`` and their neighbours ``q = p + delta``.

    ``reg_points`` points drawn on the surface (``sampler``, from the run's generator), ``delta``
    ~ N(0, ``reg_offset``^2) per axis. Drawn and evaluated once a step, by the first term that
    asks, and shared by the regularisers: one field call (and its backward) instead of one a
    term. The same call evaluates the points terms asked for before the step (:func:`requested`).

    Returns:
        ``(at_p, at_q)``: the field's outputs (:mod:`flashtex.texture.field`), each (reg_points, C).
    """
    cache = ctx.cache
    if cache.neighbours is None:
        cfg = ctx.config
        p = sampler.points(*sampler.sample(cfg.reg_points, ctx.generator))
        q = p + draws.normal(p.shape, ctx.generator, p.device) * cfg.reg_offset
        parts = [p, q, *cache.requests.values()]
        out = ctx.field(torch.cat(parts))
        split = {k: v.split([x.shape[0] for x in parts]) for k, v in out.items()}
        pieces = [{k: split[k][i] for k in split} for i in range(len(parts))]
        cache.neighbours = (pieces[0], pieces[1])
        cache.answers = dict(zip(cache.requests, pieces[2:], strict=True))
    return cache.neighbours


def requested(ctx: StepContext, name: str) -> Outputs:
    """The field at the points term ``name`` asked for this step (its ``request``), from the
    step's shared call when one was made (:func:`surface_neighbours`), else evaluated now."""
    answers = ctx.cache.answers
    if name not in answers:
        answers[name] = ctx.field(ctx.cache.requests[name])
    return answers[name]
