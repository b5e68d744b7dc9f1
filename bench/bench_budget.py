"""Measure the peak memory of the steps :mod:`flashtex.core.budget` estimates, beside its estimates.

Each case runs in a fresh child process (peak RSS is a high-water mark: one process per case)
after a small warm-up run of the same code, so imports and one-time tables are not counted; the
measure is the peak minus the resident memory just before the case. Linux only (/proc).
A line per case: the measured peak, the estimate, and their ratio, which must stay < 1 (the
estimate is an upper bound) and should not be far below (it would refuse work that fits).

    .venv/bin/python bench/bench_budget.py            # ~2 min on 2 cores
    .venv/bin/python bench/bench_budget.py --quick    # smaller sizes, ~30 s

CPU only: on a GPU the same buffers live in VRAM (torch.cuda.max_memory_allocated would measure
them); the CPU figures are what the RAM budget uses.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CASE = r"""
import json, resource, sys, tempfile
sys.path.insert(0, {repo!r})
import torch, trimesh
from flashtex.core import budget
from flashtex.mesh.load import load_mesh

def peak():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024

def now():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize()

kind, n, k = {kind!r}, {n}, {k}
tmp = tempfile.mkdtemp()
ball = tmp + "/ball.stl"
trimesh.creation.icosphere(subdivisions=5).export(ball)
if kind == "load":
    path = tmp + "/big.stl"
    trimesh.creation.icosphere(subdivisions=n).export(path)
    load_mesh(ball)
    base = now()
    faces = load_mesh(path, max_faces=10**8).num_faces
    measured, estimate = peak() - base, budget.mesh_load_bytes(faces)
else:
    from flashtex.render.cameras import orbit_cameras
    from flashtex.light.builtin import default_light
    from flashtex.texture.procedural import ProceduralField
    from flashtex.render.gbuffer import RenderMesh
    from flashtex.render.condition import render_light_condition
    mesh = load_mesh(ball)
    light = default_light()
    field = ProceduralField("checker")
    if kind == "condition":
        rm = RenderMesh.from_mesh(mesh)
        cams = orbit_cameras([float(i * 37 % 360) for i in range(k)], [10.0] * k)
        render_light_condition(rm, cams[:1], light, 64, 64)
        base = now()
        render_light_condition(rm, cams, light, n, n)
        measured, estimate = peak() - base, budget.condition_bytes(k, n)
    elif kind == "turntable":
        from flashtex.render.turntable import render_turntable
        rm = RenderMesh.from_mesh(mesh)
        render_turntable(rm, light, field=field, frames=1, size=64)
        base = now()
        render_turntable(rm, light, field=field, frames=k, size=n, supersample=2)
        measured, estimate = peak() - base, budget.turntable_bytes(k, n, 2)
    elif kind == "bake":
        from flashtex.texture.bake import bake_field, ensure_uv
        m = ensure_uv(mesh, resolution=n)
        bake_field(m, field, resolution=512)
        base = now()
        bake_field(m, field, resolution=n)
        measured, estimate = peak() - base, budget.bake_bytes(n)
    elif kind == "train":
        from flashtex.texture.bake import ensure_uv
        from flashtex.render.cameras import canonical_cameras
        from flashtex.texture.hashgrid import HashGridConfig, HashGridField
        from flashtex.stage2.config import OptimizeConfig
        from flashtex.stage2.train import train_texture
        m = ensure_uv(mesh, resolution=512)
        refs = torch.rand(4, n, n, 3)
        grid = HashGridField(HashGridConfig(levels=8, log2_table_size=14))
        small = OptimizeConfig(iterations=2, resolution=64)
        train_texture(m, grid, torch.rand(4, 64, 64, 3), canonical_cameras(), light, small, warmup=2)
        base = now()
        config = OptimizeConfig(iterations=k, resolution=n)
        train_texture(m, grid, refs, canonical_cameras(), light, config, warmup=k)
        measured, estimate = peak() - base, budget.train_bytes(4, n)
print(json.dumps({{"measured": measured, "estimate": estimate}}))
"""


def run_case(kind: str, n: int, k: int) -> dict:
    code = CASE.format(repo=str(REPO), kind=kind, n=n, k=k)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes")
    args = parser.parse_args()
    cases = [
        ("condition", 512, 16),
        ("condition", 1024, 4),
        ("turntable", 512, 16),
        ("turntable", 1024, 4),
        ("bake", 1024, 0),
        ("bake", 2048, 0),
        ("load", 7, 0),
        ("train", 256, 3),
        ("train", 512, 2),
    ]
    if args.quick:
        cases = [c for c in cases if c[1] <= 512 or c[0] in ("bake", "load")][:6]
    print(f"{'case':<22}{'measured':>12}{'estimate':>12}{'ratio':>8}")
    from flashtex.core.budget import format_bytes

    for kind, n, k in cases:
        r = run_case(kind, n, k)
        label = f"{kind} {n}" + (f" x{k}" if k else "")
        ratio = r["measured"] / r["estimate"]
        print(f"{label:<22}{format_bytes(r['measured']):>12}{format_bytes(r['estimate']):>12}{ratio:>8.2f}")


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    main()
