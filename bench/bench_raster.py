"""Benchmark: primary visibility of a ~100k-face mesh, every available backend side by side.

Rasterises the 4 canonical views at 512^2 with each backend ``--repeats`` times in one process
and prints the median time and throughput (pixels = primary rays per second), the agreement of
triangle ids with the torch reference, and Embree's BVH build time on its own (the timed
``rasterize`` calls reuse the cached BVH, as repeated calls on one mesh do).

    .venv/bin/python bench/bench_raster.py [--size 512] [--repeats 5] [--device cpu] [--threads 2]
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

from flashtex.mesh.normalize import normalize_mesh
from flashtex.render.cameras import canonical_cameras
from flashtex.render.raster import available_backends, rasterize
from flashtex.render.raster_embree import MeshRaycaster


def make_mesh(device: str) -> tuple[torch.Tensor, torch.Tensor]:
    """A torus of 102,400 triangles, normalised to max |coord| = 1."""
    tm = trimesh.creation.torus(1.0, 0.35, major_sections=256, minor_sections=200)
    v, _ = normalize_mesh(np.asarray(tm.vertices))
    return (
        torch.from_numpy(v).to(device),
        torch.from_numpy(np.asarray(tm.faces, dtype=np.int64)).to(device),
    )


def timed(fn, device: str) -> float:
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    t = time.perf_counter()
    fn()
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return time.perf_counter() - t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    args = parser.parse_args()
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    v, t = make_mesh(args.device)
    cams = canonical_cameras()
    size, n_pix = args.size, len(cams) * args.size * args.size
    backends = available_backends()
    if not args.device.startswith("cuda") and "nvdiffrast" in backends:
        backends.remove("nvdiffrast")  # needs CUDA tensors
    print(
        f"mesh: {t.shape[0]} faces, {v.shape[0]} vertices; {len(cams)} views at {size}x{size}; "
        f"device {args.device}; torch {torch.__version__}, {torch.get_num_threads()} threads"
    )

    results = {}
    for backend in backends:
        first = timed(lambda b=backend: rasterize(v, t, cams, size, size, backend=b), args.device)
        runs = [
            timed(lambda b=backend: rasterize(v, t, cams, size, size, backend=b), args.device)
            for _ in range(args.repeats)
        ]
        results[backend] = (
            first,
            statistics.median(runs),
            rasterize(v, t, cams, size, size, backend=backend),
        )

    ref = results["torch"][2]
    print(
        f"\n{'backend':<11} {'first s':>8} {'median s':>9} {'Mpix/s':>8} {'covered':>8} {'ids = torch':>12}"
    )
    for backend, (first, med, vis) in results.items():
        face = vis.face.cpu()
        either = (face >= 0) | ref.mask().cpu()
        agree = ((face == ref.face.cpu()) & either).sum() / either.sum()
        print(
            f"{backend:<11} {first:>8.3f} {med:>9.3f} {n_pix / med / 1e6:>8.2f} "
            f"{float(vis.mask().float().mean()):>8.3f} {float(agree):>12.5f}"
        )

    if "embree" in results:
        builds = [timed(lambda: MeshRaycaster(v, t), "cpu") for _ in range(args.repeats)]
        print(f"\nembree BVH build (MeshRaycaster, not cached): median {statistics.median(builds):.3f} s")
    print("first s: the first call (includes the Embree BVH build on a cache miss); median of the rest.")


if __name__ == "__main__":
    main()
