"""What one material a part costs a reconstruction on the CPU: the same fit with and without it.

    .venv/bin/python bench/bench_part_cost.py [--iterations 40] [--runs 2] [--resolution 512]

The reference-images workflow's stage 2 on the striped vase (the pack's own renders at the 4
canonical views, shadows on, orbit jitter off, the CPU's share of the pixels a step), trained by
``train_texture`` with ``lambda_parts`` 0 and with the workflow's 100, alternating run by run so
the machine's drift falls on both. Prints each run's total and the stages the library logs: the
shadows, the part fit and starting the field at the part materials
(:mod:`flashtex.stage2.part_materials`); then the medians and what the rest of the difference
comes to a step (the anchor term's points in every step). Time it with nothing else running.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flashtex.core.stage_times import find_stages  # noqa: E402
from flashtex.light.builtin import default_light  # noqa: E402
from flashtex.mesh.vase import vase_mesh  # noqa: E402
from flashtex.render.cameras import canonical_cameras  # noqa: E402
from flashtex.render.gbuffer import RenderMesh, render_views  # noqa: E402
from flashtex.stage2.config import compose_recipe  # noqa: E402
from flashtex.stage2.train import train_texture  # noqa: E402
from flashtex.texture.bake import ensure_uv  # noqa: E402
from flashtex.texture.hashgrid import HashGridConfig, HashGridField  # noqa: E402
from flashtex.texture.procedural import ProceduralField  # noqa: E402

WORKFLOW_PARTS = 100.0  # lambda_parts of workflows/api/flashtex_reference_images.json


class StageTimes(logging.Handler):
    """Collects the seconds of the library's timed stages from its log records."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.seconds: dict[str, float] = {}

    def emit(self, record: logging.LogRecord) -> None:
        for stage in find_stages(record.getMessage()):
            self.seconds[stage.name] = stage.seconds


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--iterations", type=int, default=40)
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--resolution", type=int, default=512)
    args = parser.parse_args()
    log = logging.getLogger("flashtex")
    log.setLevel(logging.INFO)
    mesh = RenderMesh.from_mesh(ensure_uv(vase_mesh(), "auto", 1024))
    truth = ProceduralField("stripes", frequency=5.0, roughness=0.35, metallic=0.0)
    cams, light, res = canonical_cameras(), default_light(), args.resolution
    refs = render_views(mesh, truth, cams, light, res)
    print(f"vase, 4 x {res}^2, {args.iterations} iterations, torch threads {torch.get_num_threads()}")
    totals: dict[float, list[float]] = {0.0: [], WORKFLOW_PARTS: []}
    stages: dict[str, list[float]] = {"part fit": [], "field start": []}  # of the runs with parts
    for run in range(args.runs):
        for weight in totals:
            config = compose_recipe("cpu", iterations=args.iterations, resolution=res, seed=0, jitter_deg=0.0,
                                    occlusion=True, lambda_parts=weight)  # fmt: skip
            handler = StageTimes()
            log.addHandler(handler)
            start = time.perf_counter()
            train_texture(mesh, HashGridField(HashGridConfig(seed=0)), refs, cams, light, config)
            totals[weight].append(time.perf_counter() - start)
            log.removeHandler(handler)
            timed = ", ".join(f"{k} {v:.1f} s" for k, v in handler.seconds.items())
            print(f"run {run + 1}, lambda_parts {weight:g}: {totals[weight][-1]:.1f} s ({timed})", flush=True)
            if weight:
                for name, seconds in stages.items():
                    seconds.append(handler.seconds[name])
    without, with_parts = (statistics.median(totals[w]) for w in totals)
    fit, start = (statistics.median(seconds) for seconds in stages.values())
    per_step = (with_parts - without - fit - start) / args.iterations
    print(f"\nmedians of {args.runs}: without {without:.1f} s, with {with_parts:.1f} s, "
          f"difference {with_parts - without:.1f} s")  # fmt: skip
    print(f"part fit {fit:.1f} s, field start {start:.1f} s, the rest {per_step:.3f} s a step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
