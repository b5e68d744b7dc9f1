"""Benchmark: LoadMesh + unwrap + bake at 2048^2 on a ~100k-face mesh, beside plain xatlas.

Runs each phase ``--repeats`` times in one process and prints medians, plus the ratio of the
pack's own time (load + bake + export) to a plain ``xatlas.parametrize`` of the same mesh,
measured in the same run (run in a child process, as the pack runs xatlas).

    .venv/bin/python bench/bench_bake.py [--faces 100000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flashtex.mesh.load import load_mesh
from flashtex.mesh.unwrap import unwrap_uv
from flashtex.texture.bake import BakedMesh, bake_field, fill_gutters, surface_points
from flashtex.texture.gltf import write_glb
from flashtex.texture.procedural import ProceduralField
from flashtex.texture.uv_raster import rasterize_uv

PLAIN_XATLAS = """
import sys, time, numpy as np, trimesh, xatlas
m = trimesh.load(sys.argv[1], process=False)
t = time.perf_counter()
xatlas.parametrize(np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32))
print(time.perf_counter() - t)
"""


def make_mesh(faces: int, path: Path) -> None:
    """A torus with a bumpy minor radius: evenly tessellated, xatlas's slow case."""
    major = int(np.sqrt(faces / 2 * 1.6))
    minor = int(faces / 2 / major)
    tm = trimesh.creation.torus(1.0, 0.35, major_sections=major, minor_sections=minor)
    v = tm.vertices
    bump = 1 + 0.05 * np.sin(9 * np.arctan2(v[:, 1], v[:, 0]))
    tm.vertices = v * bump[:, None]
    tm.export(path)


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def one_run(path: Path, R: int, field, tmp: Path, add) -> None:
    mesh, dt = timed(lambda: load_mesh(path))
    add("load (OBJ, weld, normalise)", dt)
    uv_mesh, dt = timed(lambda: unwrap_uv(mesh, resolution=R, padding=max(2, R // 512)))
    add("unwrap (xatlas in parts, child process)", dt)
    raster, dt = timed(lambda: rasterize_uv(uv_mesh.v_uv, uv_mesh.t_pos_idx, R))
    add("bake: UV rasterise", dt)
    points, dt = timed(lambda: surface_points(uv_mesh.v_pos, uv_mesh.t_pos_idx, raster.face, raster.bary))
    add("bake: surface points", dt)

    def evaluate() -> torch.Tensor:
        values = torch.zeros(R * R, 8)
        with torch.no_grad():
            s = field(torch.from_numpy(points))
        values[torch.from_numpy(raster.texel)] = torch.cat([s[k] for k in s], 1)
        return values

    values, dt = timed(evaluate)
    add("bake: field + scatter", dt)
    mask = torch.from_numpy(raster.mask())
    _, dt = timed(lambda: fill_gutters(values.view(R, R, 8), mask))
    add("bake: gutter fill", dt)
    maps, dt = timed(lambda: bake_field(uv_mesh, field, R))
    add("bake total (bake_field)", dt)
    _, dt = timed(lambda: write_glb(BakedMesh(uv_mesh, maps), tmp / "out.glb"))
    add("export GLB", dt)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--faces", type=int, default=100_000)
    ap.add_argument("--resolution", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--xatlas-repeats", type=int, default=1, help="plain xatlas runs (slow: ~1 min each)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    path = tmp / "bench.obj"
    make_mesh(args.faces, path)
    field = ProceduralField("checker", bump=0.3)
    R = args.resolution
    rows: dict[str, list[float]] = {}

    def add(name: str, seconds: float) -> None:
        rows.setdefault(name, []).append(seconds)

    for _ in range(args.repeats):
        one_run(path, R, field, tmp, add)

    for _ in range(args.xatlas_repeats):
        out = subprocess.run([sys.executable, "-c", PLAIN_XATLAS, str(path)], capture_output=True, text=True)
        if out.returncode != 0:
            add("plain xatlas.parametrize (whole mesh)", float("nan"))
        else:
            add("plain xatlas.parametrize (whole mesh)", float(out.stdout.strip().splitlines()[-1]))

    med = {k: statistics.median(v) for k, v in rows.items()}
    faces = load_mesh(path).num_faces
    print(f"mesh: {faces} faces, textures {R}x{R}, torch threads {torch.get_num_threads()}")
    print(f"{'phase':45s} {'median s':>9s}  runs")
    for k, v in med.items():
        print(f"{k:45s} {v:9.2f}  {len(rows[k])}")
    xatlas_s = med["plain xatlas.parametrize (whole mesh)"]
    own = med["load (OBJ, weld, normalise)"] + med["bake total (bake_field)"] + med["export GLB"]
    total = own + med["unwrap (xatlas in parts, child process)"]
    print(f"pack's own time (load + bake + export): {own:.2f} s = {own / xatlas_s:.0%} of plain xatlas")
    print(f"pack total incl. unwrap: {total:.2f} s = {total / xatlas_s:.2f}x plain xatlas alone")


if __name__ == "__main__":
    main()
