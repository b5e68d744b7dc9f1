"""What shadows in the reconstruction cost: stage 2 with ``occlusion`` off vs on.

The sample vase (6.8k faces), 4 reference views at ``--resolution``, ``--iterations`` steps;
each setting run ``--repeats`` times, alternating, so both see the same machine load. Prints
the medians of the whole run's seconds, their ratio, and the one-off set-up on its own (the
shadow maps and the ratios at the reference views, :class:`flashtex.render.occlusion.ViewOcclusion`).

    .venv/bin/python bench/bench_occlusion.py [--resolution 512] [--iterations 20] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.vase import vase_mesh
from flashtex.render.cameras import canonical_cameras
from flashtex.render.gbuffer import (
    RenderMesh,
    render_views,  # noqa: E402
)
from flashtex.render.occlusion import ViewOcclusion
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.train import train_texture
from flashtex.texture.bake import ensure_uv
from flashtex.texture.hashgrid import HashGridField
from flashtex.texture.procedural import ProceduralField


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    mesh = ensure_uv(vase_mesh(), "auto", 1024)
    rm = RenderMesh.from_mesh(mesh)
    cams, light = canonical_cameras(), EnvironmentLight(studio_environment())
    refs = render_views(rm, ProceduralField("stripes", 5.0), cams, light, args.resolution)
    off = OptimizeConfig(iterations=args.iterations, resolution=args.resolution)
    on = replace(off, occlusion=True)
    times: dict[str, list[float]] = {"off": [], "on": [], "set-up": []}
    for _ in range(args.repeats):
        for name, config in (("off", off), ("on", on)):
            t = time.perf_counter()
            train_texture(mesh, HashGridField(), refs, cams, light, config, warmup=args.iterations)
            times[name].append(time.perf_counter() - t)
        t = time.perf_counter()
        ViewOcclusion(rm, cams, args.resolution, light)
        times["set-up"].append(time.perf_counter() - t)
    a, b, s = (statistics.median(times[k]) for k in ("off", "on", "set-up"))
    print(f"stage 2, {args.iterations} iterations at 4 x {args.resolution}^2, medians of {args.repeats}, "
          f"{torch.get_num_threads()} threads")  # fmt: skip
    print(f"occlusion off {a:.1f} s, on {b:.1f} s, ratio {b / a:.2f}; set-up alone {s:.1f} s, "
          f"per step beyond it {(b - a - s) / args.iterations * 1000:+.0f} ms")  # fmt: skip


if __name__ == "__main__":
    main()
