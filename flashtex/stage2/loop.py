"""Stage 2 of FlashTex: optimise a texture field against reference views (plus pluggable terms).

The loop (Adam, lr 0.01) renders the field on the mesh, evaluates each active
:class:`~flashtex.stage2.context.LossTerm` and steps the optimiser. The reconstruction term compares
renders at the (jittered) canonical cameras under the reference light with the reference views, on
the pixels the mesh covers only; the regulariser keeps albedo smooth under a small random 3D offset.
The SDS term of the diffusion guidance plugs in as one more term;
:class:`~flashtex.stage2.schedule.Schedule` is the one place that decides which terms run at a step
(docs/design.md: 50 warm-up steps of reconstruction, then SDS and reconstruction alternate).

Images: references are ComfyUI IMAGE tensors, (N, H, W, 3) float32 display sRGB in [0, 1];
renders are linear and converted to display sRGB (clamped) before comparison.

Device: the loop runs where the :class:`~flashtex.render.gbuffer.RenderMesh` is; the field is copied
there, references and cameras are moved there, and the light must be there (``light.to``). Small
random draws come from one CPU generator (:mod:`flashtex.core.draws`), and losses stay on the device
until the run ends, so a step reads nothing back but the rasteriser's chunk sizes.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import torch

from ..render.gbuffer import RenderMesh
from .config import OptimizeConfig
from .context import StepContext
from .schedule import Schedule


@dataclass
class OptimizeResult:
    """The trained field (on the device it was trained on), the per-step losses by term name
    (as Python floats, read back once when the run ended) and the run's wall time."""

    field: torch.nn.Module
    losses: list[dict[str, float]] = field(default_factory=list)
    seconds: float = 0.0


def optimize_field(
    field_: torch.nn.Module,
    mesh: RenderMesh,
    terms: Sequence,
    config: OptimizeConfig | None = None,
    schedule: Schedule | None = None,
    on_step: Callable[[int, int, dict[str, torch.Tensor]], None] | None = None,
) -> OptimizeResult:
    """Train a copy of ``field_`` on the mesh's device (the input is never changed: ComfyUI
    reuses cached outputs).

    Args:
        field_: a torch module following the :mod:`flashtex.texture.field` protocol, on any device.
        mesh: the mesh to render; the run happens on its device.
        terms: loss terms (:class:`flashtex.stage2.context.LossTerm`); the ``schedule``
            switches them by their ``kind``.
        schedule: which kinds run when (default: reconstruction and regulariser every step).
        on_step: called after each step with (step + 1, total, losses), the losses of the terms
            that ran as 0-dim tensors on the device (reading one waits for the device); an
            exception it raises (ComfyUI's interrupt) ends the loop and propagates to the caller.

    Returns:
        The trained copy and the per-step losses. Deterministic on CPU for a ``config.seed``.
    """
    config = config or OptimizeConfig()
    config.validate()
    schedule = schedule or Schedule()
    trained = copy.deepcopy(field_).to(mesh.device)
    trained.train()
    for p in trained.parameters():
        p.requires_grad_(True)
    # The fused kernel is 2-3x faster than the default on the CPU (bench/bench_optimize.py); CUDA
    # keeps the default it was measured with.
    fused = True if mesh.device.type == "cpu" else None
    opt = torch.optim.Adam(trained.parameters(), lr=config.lr, betas=(0.9, 0.99), eps=1e-15, fused=fused)
    gen = torch.Generator().manual_seed(config.seed)
    records: list[dict[str, torch.Tensor]] = []
    t0 = time.perf_counter()
    # Terms may draw from the global CPU RNG (a guidance adapter's model code): seed it too, and
    # leave the caller's state as it was.
    with torch.random.fork_rng(devices=[]):
        torch.default_generator.manual_seed(config.seed)
        for step in range(config.iterations):
            ctx = StepContext(step, trained, mesh, config, gen, schedule)
            opt.zero_grad(set_to_none=True)
            total = None
            record: dict[str, torch.Tensor] = {}
            active = [t for t in terms if schedule.active(t.kind, step)]
            for term in active:
                points = term.request(ctx) if hasattr(term, "request") else None
                if points is not None:
                    ctx.cache.requests[term.name] = points
            for term in active:
                value = term(ctx)
                if value is None:
                    continue
                record[term.name] = value.detach()
                total = value if total is None else total + value
            if total is not None:
                total.backward()
                opt.step()
            records.append(record)
            if on_step is not None:
                on_step(step + 1, config.iterations, record)
    trained.eval()
    return OptimizeResult(trained, _read_back(records), time.perf_counter() - t0)


def _read_back(records: list[dict[str, torch.Tensor]]) -> list[dict[str, float]]:
    """The per-step loss tensors as floats, with one read-back from the device."""
    values = [v.float().reshape(()) for r in records for v in r.values()]
    flat = iter(torch.stack(values).tolist() if values else [])
    return [{k: next(flat) for k in r} for r in records]
