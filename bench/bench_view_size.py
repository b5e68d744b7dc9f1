"""Benchmark: stage 2 on the CPU at 4 x 1024^2 views against 4 x 512^2, the same iterations.

The big model families paint 1024^2 views (a 2048^2 sheet); the target is that stage 2 there costs
at most 2.5x what 4 x 512^2 costs. Both runs are the reference-images workflow's fit (exact views
of a striped vase under the studio light, no orbit jitter, the CPU's share of the pixels a step,
the recipe's ``compose_recipe``), interleaved run by run so the machine's drift hits both; it reports the
median seconds per run and the ratio, and the reconstruction PSNR at the reference views.

    .venv/bin/python bench/bench_view_size.py [--iterations 40] [--runs 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flashtex.light.builtin import default_light  # noqa: E402
from flashtex.mesh.vase import vase_mesh  # noqa: E402
from flashtex.render.cameras import canonical_cameras  # noqa: E402
from flashtex.render.gbuffer import RenderMesh, render_views  # noqa: E402
from flashtex.stage2.config import compose_recipe  # noqa: E402
from flashtex.stage2.train import train_texture  # noqa: E402
from flashtex.texture.bake import ensure_uv  # noqa: E402
from flashtex.texture.hashgrid import HashGridConfig, HashGridField  # noqa: E402
from flashtex.texture.procedural import ProceduralField  # noqa: E402


def one_run(
    mesh: RenderMesh, refs: torch.Tensor, resolution: int, iterations: int, fraction: float | None = None
) -> tuple[float, float]:
    """(seconds, PSNR of the fit's render against the references in dB); ``fraction`` of the pixels
    a step (default: the CPU's own, as the recipe composes it)."""
    cams, light = canonical_cameras(), default_light()
    config = compose_recipe(
        "cpu", iterations=iterations, resolution=resolution, seed=0, jitter_deg=0.0, pixel_fraction=fraction
    )
    start = time.perf_counter()
    result = train_texture(mesh, HashGridField(HashGridConfig(seed=0)), refs, cams, light, config)
    seconds = time.perf_counter() - start
    with torch.no_grad():
        fit = render_views(mesh, result.field, cams, light, resolution)
    mse = float((fit - refs).pow(2).mean())
    return seconds, -10.0 * torch.log10(torch.tensor(mse)).item()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=40)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--fraction-1024", type=float, help="pixels a step at 1024^2 (default: the CPU's auto)")
    args = ap.parse_args()
    mesh = RenderMesh.from_mesh(ensure_uv(vase_mesh(), "auto", 1024))
    truth = ProceduralField("stripes", frequency=5.0, roughness=0.35, metallic=0.0)
    refs = {r: render_views(mesh, truth, canonical_cameras(), default_light(), r) for r in (512, 1024)}
    times: dict[int, list[float]] = {512: [], 1024: []}
    psnr: dict[int, float] = {}
    for run in range(args.runs):
        for res in (512, 1024):
            fraction = args.fraction_1024 if res == 1024 else None
            seconds, psnr[res] = one_run(mesh, refs[res], res, args.iterations, fraction)
            times[res].append(seconds)
            print(
                f"run {run + 1}: 4 x {res}^2, {args.iterations} iterations: {seconds:.1f} s, "
                f"{psnr[res]:.1f} dB"
            )
    m512, m1024 = statistics.median(times[512]), statistics.median(times[1024])
    print(
        f"median 4 x 512^2: {m512:.1f} s, 4 x 1024^2: {m1024:.1f} s, ratio {m1024 / m512:.2f} "
        f"(target <= 2.5); PSNR {psnr[512]:.1f} / {psnr[1024]:.1f} dB"
    )


if __name__ == "__main__":
    main()
