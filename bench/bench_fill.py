"""Benchmark: what the fill of unseen surface (flashtex.stage2.fill) costs a reference-only run.

On the benchmark chain (three linked rings: 13 % of its surface no canonical view sees), it times
the one-off pairing (:func:`flashtex.stage2.fill.unseen_pairs`: the pool's visibility and nearest
neighbours) and stage-2 runs (``train_texture``) with ``lambda_fill`` 0 and 10, the two
interleaved ``--repeats`` times, so both see the same machine load. Reports the median first
step (the fill makes its pairs there) and the median of the later steps, with their ratio.

    .venv/bin/python bench/bench_fill.py [--resolution 256] [--iterations 20] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fidelity_cases import benchmark_cases  # noqa: E402

from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.render.cameras import canonical_cameras
from flashtex.render.gbuffer import (
    RenderMesh,
    render_views,  # noqa: E402
)
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.fill import unseen_pairs
from flashtex.stage2.train import train_texture
from flashtex.texture.bake import ensure_uv
from flashtex.texture.hashgrid import HashGridField


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--resolution", type=int, default=256)
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    mesh, truth = benchmark_cases()[1]
    mesh = ensure_uv(mesh, "auto", 1024)
    rm = RenderMesh.from_mesh(mesh)
    light = EnvironmentLight(studio_environment(64))
    cams, R = canonical_cameras(), args.resolution
    refs = render_views(rm, truth, cams, light, R)
    pairing = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        pairs = unseen_pairs(rm, cams, R, torch.Generator().manual_seed(0))
        pairing.append(time.perf_counter() - t0)
    per_step: dict[float, list[float]] = {0.0: [], 10.0: []}
    first: dict[float, list[float]] = {0.0: [], 10.0: []}
    for _ in range(args.repeats):
        for weight in per_step:
            stamps = [time.perf_counter()]
            cfg = OptimizeConfig(iterations=args.iterations, resolution=R, lambda_fill=weight, jitter_deg=0.0)
            train_texture(
                rm, HashGridField(), refs, cams, light, cfg, warmup=args.iterations,
                on_step=lambda *_, stamps=stamps: stamps.append(time.perf_counter()),
            )  # fmt: skip
            steps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
            first[weight].append(steps[0])  # with the fill: the pairing is made in it
            per_step[weight].extend(steps[1:])
    off, on = statistics.median(per_step[0.0]), statistics.median(per_step[10.0])
    threads = torch.get_num_threads()
    print(f"chain, {R}^2, {args.iterations} iterations x {args.repeats} interleaved runs ({threads} threads)")
    print(f"unseen: {100 * (1 - pairs.seen_fraction):.1f}% of the surface, {len(pairs)} of 65536 pool points")
    print(f"pairing (once a run): median {statistics.median(pairing):.2f} s")
    a, b = statistics.median(first[0.0]), statistics.median(first[10.0])
    print(f"first step without / with fill: median {a:.2f} / {b:.2f} s")
    print(f"later steps without fill: median {off * 1000:.0f} ms")
    print(f"later steps with fill:    median {on * 1000:.0f} ms  (ratio {on / off:.3f})")


if __name__ == "__main__":
    main()
