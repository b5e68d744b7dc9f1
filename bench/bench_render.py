"""Benchmark: the 1024^2 light-condition sheet (4 views of 512^2) on a ~100k-face mesh.

Times each phase (visibility, attribute interpolation, shading of the three materials) per
visibility backend, side by side in one run; medians of ``--repeats``.

    .venv/bin/python bench/bench_render.py [--repeats 5] [--threads N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.normalize import normalize_mesh
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.cameras import canonical_cameras
from flashtex.render.condition import render_light_condition
from flashtex.render.gbuffer import RenderMesh, surface
from flashtex.render.raster import available_backends, rasterize


def bench_mesh(faces: int) -> Mesh:
    major = int(np.sqrt(faces / 2 * 1.6))
    tm = trimesh.creation.torus(1.0, 0.35, major_sections=major, minor_sections=int(faces / 2 / major))
    v, to_world = normalize_mesh(np.asarray(tm.vertices))
    return Mesh(v, np.asarray(tm.faces, dtype=np.int64), None, to_world, "torus")


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up (BVH build, allocator)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--faces", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch's default)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    mesh = bench_mesh(args.faces)
    rm = RenderMesh.from_mesh(mesh)
    cams = canonical_cameras()
    t = time.perf_counter()
    light = EnvironmentLight(studio_environment())
    light_s = time.perf_counter() - t
    print(f"mesh: {mesh.num_faces} faces; 4 views x 512^2; torch threads {torch.get_num_threads()}")
    print(f"environment light build (prefiltering, once per light): {light_s:.2f} s")
    print(f"{'backend':10s} {'visibility':>10s} {'surface':>9s} {'sheet total':>12s} {'Mrays/s':>8s}")
    for backend in [b for b in available_backends() if b != "nvdiffrast"]:
        vis_s = median_time(
            lambda b=backend: rasterize(rm.v_pos, rm.t_pos_idx, cams, 512, 512, backend=b), args.repeats
        )
        surf_s = median_time(lambda b=backend: surface(rm, cams, 512, 512, b), args.repeats)
        total_s = median_time(
            lambda b=backend: render_light_condition(rm, cams, light, 512, 512, backend=b), args.repeats
        )
        print(f"{backend:10s} {vis_s:10.3f} {surf_s:9.3f} {total_s:12.3f} {4 * 512 * 512 / vis_s / 1e6:8.2f}")


if __name__ == "__main__":
    main()
