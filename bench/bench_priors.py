"""What the material priors cost: stage-2 iterations with them off vs at the defaults.

The sample vase, 4 reference views at ``--resolution``, ``--iterations`` stage-2 steps (the bump
trained: the mesh has UVs); each setting run ``--repeats`` times, alternating, so both see the
same machine load. Prints the median seconds per iteration of each and their ratio.

    .venv/bin/python bench/bench_priors.py [--resolution 256] [--iterations 20] [--repeats 3]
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
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.train import train_texture
from flashtex.texture.bake import ensure_uv
from flashtex.texture.hashgrid import HashGridField
from flashtex.texture.procedural import ProceduralField


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=256)
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(torch.get_num_threads())
    mesh = ensure_uv(vase_mesh(), "auto", 1024)
    cams, light = canonical_cameras(), EnvironmentLight(studio_environment())
    refs = render_views(
        RenderMesh.from_mesh(mesh), ProceduralField("stripes", 5.0), cams, light, args.resolution
    )
    on = OptimizeConfig(iterations=args.iterations, resolution=args.resolution)
    off = replace(on, lambda_metallic_binary=0.0, lambda_roughness_smooth=0.0, lambda_bump=0.0)
    times: dict[str, list[float]] = {"off": [], "defaults": []}
    for _ in range(args.repeats):
        for name, config in (("off", off), ("defaults", on)):
            t = time.perf_counter()
            train_texture(mesh, HashGridField(), refs, cams, light, config, warmup=args.iterations)
            times[name].append((time.perf_counter() - t) / args.iterations)
    a, b = statistics.median(times["off"]), statistics.median(times["defaults"])
    print(f"priors at the defaults: metallic binary {on.lambda_metallic_binary}, roughness smooth "
          f"{on.lambda_roughness_smooth}, bump {on.lambda_bump}")  # fmt: skip
    print(f"seconds per stage-2 iteration (4 x {args.resolution}^2, medians of {args.repeats}): "
          f"off {a:.3f}, defaults {b:.3f}, ratio {b / a:.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
