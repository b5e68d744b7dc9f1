"""What the sampled specular costs a reconstruction step: split sum against sampled, side by side.

One reconstruction step (render, loss, backward; no regulariser) of a fresh hash-grid field on
the metal asset (``fidelity_cases.metal_mesh``) at the 4 reference views, with shadows, the
settings of the reference-images workflow, alternating the two specular models step by step so
the machine's noise falls on both. Prints the median step time of each and their ratio, for:

* ``cpu``: a quarter of the pixels a step (the CPU's share), exact rays (Embree) when present;
* ``gpu sizes``: every pixel of 4 x 512^2, as the GPU check runs, with the shadow maps answering
  (what a GPU uses), timed here on the CPU: the ratio, not the time, is what carries over.

    .venv/bin/python bench/bench_sampled_specular.py [--resolution 512] [--steps 12]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from fidelity_cases import metal_mesh  # noqa: E402

import flashtex.stage2.reconstruction as reconstruction  # noqa: E402
from flashtex.light.builtin import studio_environment  # noqa: E402
from flashtex.light.prefiltered import EnvironmentLight  # noqa: E402
from flashtex.render.cameras import canonical_cameras  # noqa: E402
from flashtex.render.gbuffer import RenderMesh, render_views  # noqa: E402
from flashtex.stage2.config import OptimizeConfig  # noqa: E402
from flashtex.stage2.context import StepContext  # noqa: E402
from flashtex.stage2.reconstruction import ReconstructionTerm  # noqa: E402
from flashtex.texture.hashgrid import HashGridConfig, HashGridField  # noqa: E402


def step_times(res: int, fraction: float, steps: int, maps_only: bool) -> dict[str, list[float]]:
    mesh, truth = metal_mesh()
    rm = RenderMesh.from_mesh(mesh)
    light = EnvironmentLight(studio_environment())
    cams = canonical_cameras()
    refs = render_views(rm, truth, cams, light, res)
    if maps_only:
        reconstruction.blocker_for = lambda m, maps: maps()
    runs = {}
    for specular in ("split_sum", "sampled"):
        config = OptimizeConfig(resolution=res, occlusion=True, jitter_deg=0.0, pixel_fraction=fraction,
                                specular=specular)  # fmt: skip
        field = HashGridField(HashGridConfig(ranges="gltf"))
        term = ReconstructionTerm.from_config(refs, cams, light, config)
        ctx = StepContext(60, field, rm, config, torch.Generator().manual_seed(0))
        t = time.perf_counter()
        term(ctx).backward()  # the set-up: shadows, tiles, the blocker
        print(f"  {specular}: set-up and first step {time.perf_counter() - t:.1f} s", flush=True)
        runs[specular] = (term, ctx, field)
    times: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(steps):
        for specular, (term, ctx, field) in runs.items():
            field.zero_grad(set_to_none=True)
            t = time.perf_counter()
            term(ctx).backward()
            times[specular].append(time.perf_counter() - t)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--steps", type=int, default=12)
    args = ap.parse_args()
    rows = []
    for name, fraction, maps_only in (("cpu", 0.25, False), ("gpu sizes", 1.0, True)):
        print(f"{name}: 4 x {args.resolution}^2, {fraction:g} of the pixels a step", flush=True)
        times = step_times(args.resolution, fraction, args.steps, maps_only)
        a, b = statistics.median(times["split_sum"]), statistics.median(times["sampled"])
        rows.append((name, fraction, a, b))
    print(f"\nreconstruction step, median of {args.steps} (alternating), {torch.get_num_threads()} threads")
    print(f"{'case':10s} {'pixels':>6s} {'split sum':>11s} {'sampled':>9s} {'ratio':>6s}")
    for name, fraction, a, b in rows:
        print(f"{name:10s} {fraction:6g} {a:9.3f} s {b:7.3f} s {b / a:6.2f}")


if __name__ == "__main__":
    main()
