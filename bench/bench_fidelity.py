"""Texture-fidelity benchmark on ground truth: stage 2 (reference-only) vs back-projection.

For each test mesh with a known procedural material (albedo, roughness, metallic): render the
4 canonical views under the studio light -> reference views; (1) optimise a hash-grid texture
on them and bake it to UV maps, (2) the paper's baseline: back-project the 4 views onto the UV
map (each texel takes the colour of the view that sees it most head-on; lighting stays baked
in; roughness 0.5, metallic 0). Render 8 held-out views of both bakes and of the ground truth
(a) under the training light and (b) under the outdoor light, and compare (PSNR and SSIM in
display sRGB, masked to the object). Prints one table.

    .venv/bin/python bench/bench_fidelity.py [--iterations 200] [--resolution 256]

``--blender``: the same question asked of an independent renderer, Blender Cycles, which renders
the ground truth (the references and the held-out views) and the pack's GLBs
(``bench/blender_fidelity.py``; set up Blender once with ``bash scripts/setup_blender.sh``).

    .venv/bin/python bench/bench_fidelity.py --blender [--iterations 400] [--samples 64]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from fidelity_cases import back_project, benchmark_cases, held_out_cameras, psnr_ssim

from flashtex.core.color import linear_to_display
from flashtex.light.builtin import outdoor_environment, studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.render.cameras import canonical_cameras
from flashtex.render.gbuffer import (
    RenderMesh,
    material_from_field,
    material_from_maps,
    render_views,  # noqa: E402
    shade_surface,
    surface,
)
from flashtex.stage2.config import SPECULAR_MODELS, OptimizeConfig, compose_recipe
from flashtex.stage2.loop import optimize_field
from flashtex.stage2.reconstruction import ReconstructionTerm
from flashtex.stage2.regularisers import AlbedoSmoothnessTerm
from flashtex.texture.bake import bake_field, ensure_uv
from flashtex.texture.hashgrid import HashGridField
from flashtex.texture.ranges import RANGE_PRESETS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--resolution", type=int, default=256)
    ap.add_argument("--texture", type=int, default=1024)
    ap.add_argument("--only", default="", help="run only the mesh with this name (vase, chain, mushroom)")
    ap.add_argument(
        "--blender", action="store_true", help="ground truth and results rendered by Blender Cycles"
    )
    ap.add_argument("--samples", type=int, default=64, help="--blender: Cycles samples per pixel")
    ap.add_argument("--held-out", type=int, default=6, help="--blender: held-out views")
    ap.add_argument(
        "--priors", default=None, help="--blender: weights 'metallic,roughness,bump' (default: the pack's)"
    )
    ap.add_argument(
        "--occlusion",
        choices=("on", "off"),
        default="on",
        help="--blender: shadows in stage 2's reconstruction (the reference-images workflow: on)",
    )
    ap.add_argument(
        "--jitter",
        type=float,
        default=0.0,
        help="--blender: orbit jitter, degrees (the reference-images workflow: 0, its views are exact)",
    )
    ap.add_argument(
        "--pixel-jitter", type=float, default=None, help="--blender: sub-pixel jitter (default: the pack's)"
    )
    ap.add_argument(
        "--seed", type=int, default=0, help="--blender: seed of stage 2's draws (jitter, regulariser points)"
    )
    ap.add_argument(
        "--fill", type=float, default=None, help="--blender: weight of the unseen fill (default: the pack's)"
    )
    ap.add_argument(
        "--pixel-fraction",
        type=float,
        default=None,
        help="--blender: share of the reference pixels a step shades (default: the CPU's, as the workflow)",
    )
    ap.add_argument(
        "--specular",
        choices=SPECULAR_MODELS,
        default="split_sum",
        help="--blender: stage 2's specular (the reference-images workflow: split_sum; sampled: the mesh "
        "in the lobe)",
    )
    ap.add_argument(
        "--ranges",
        choices=tuple(RANGE_PRESETS),
        default="gltf",
        help="--blender: the field's output ranges (the reference-images workflow: gltf)",
    )
    ap.add_argument(
        "--parts",
        type=float,
        default=100.0,
        help="--blender: weight of one material a part, lambda_parts (the reference-images workflow: 100)",
    )
    ap.add_argument(
        "--ssim",
        type=float,
        default=None,
        help="--blender: SSIM's share of the reconstruction loss, ssim_weight (default: the specular's)",
    )
    args = ap.parse_args()
    if args.blender:
        import blender_fidelity

        d = OptimizeConfig()
        defaults = (d.lambda_metallic_binary, d.lambda_roughness_smooth, d.lambda_bump)
        priors = tuple(float(x) for x in args.priors.split(",")) if args.priors else defaults
        settings = blender_fidelity.Settings(
            args.iterations,
            args.resolution,
            args.texture,
            args.samples,
            args.held_out,
            args.only,
            priors,
            args.occlusion == "on",
            args.jitter,
            d.pixel_jitter if args.pixel_jitter is None else args.pixel_jitter,
            args.seed,
            d.lambda_fill if args.fill is None else args.fill,
            compose_recipe("cpu", resolution=args.resolution, pixel_fraction=args.pixel_fraction).fraction,
            args.specular,
            args.ranges,
            args.parts,
            compose_recipe("cpu", specular=args.specular, ssim_weight=args.ssim).ssim_weight,
        )
        blender_fidelity.print_table(blender_fidelity.run(settings), settings)
        return
    train_light = EnvironmentLight(studio_environment())
    other_light = EnvironmentLight(outdoor_environment())
    cams, held = canonical_cameras(), held_out_cameras(8, 20.0)
    R = args.resolution
    rows = []
    for mesh, truth in benchmark_cases():
        if args.only and mesh.name != args.only:
            continue
        t0 = time.perf_counter()
        mesh = ensure_uv(mesh, "auto", args.texture)
        rm = RenderMesh.from_mesh(mesh)
        refs = render_views(rm, truth, cams, train_light, R)
        result = optimize_field(
            HashGridField(),
            rm,
            [ReconstructionTerm(refs, cams, train_light), AlbedoSmoothnessTerm(rm)],
            OptimizeConfig(iterations=args.iterations, resolution=R),
        )
        with torch.no_grad():
            ours = bake_field(mesh, result.field, args.texture)
            base = back_project(mesh, refs, cams, R, args.texture)
            surf = surface(rm, held, R, R)
            gt_mat = material_from_field(truth, surf)
            for light_name, light in (("training light", train_light), ("other light", other_light)):
                gt = linear_to_display(shade_surface(surf, gt_mat, light))
                for method, maps in (("stage 2 (ours)", ours), ("back-projection", base)):
                    img = linear_to_display(shade_surface(surf, material_from_maps(maps, surf), light))
                    p, s = psnr_ssim(img, gt, surf.mask)
                    rows.append((mesh.name, mesh.num_faces, light_name, method, p, s))
        print(f"[{mesh.name}: {time.perf_counter() - t0:.0f} s]", flush=True)
    print(f"\n8 held-out views at {R}^2, {args.iterations} iterations, maps {args.texture}^2")
    print("masked to the object; PSNR in dB and SSIM on display sRGB")
    print(f"{'mesh':10s} {'faces':>6s} {'light':15s} {'method':16s} {'PSNR':>6s} {'SSIM':>6s}")
    for name, faces, light_name, method, p, s in rows:
        print(f"{name:10s} {faces:6d} {light_name:15s} {method:16s} {p:6.2f} {s:6.3f}")
    for light_name in ("training light", "other light"):
        for method in ("stage 2 (ours)", "back-projection"):
            vals = [r[4] for r in rows if r[2] == light_name and r[3] == method]
            print(f"mean {light_name:15s} {method:16s} {np.mean(vals):6.2f} dB")


if __name__ == "__main__":
    main()
