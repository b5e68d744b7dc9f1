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
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from flashtex.bake import TextureMaps, bake_field, ensure_uv, fill_gutters, surface_points  # noqa: E402
from flashtex.cameras import canonical_cameras, orbit_cameras  # noqa: E402
from flashtex.color import linear_to_display, srgb_to_linear  # noqa: E402
from flashtex.demo import reference_views  # noqa: E402
from flashtex.environments import outdoor_environment, studio_environment  # noqa: E402
from flashtex.envlight import EnvironmentLight  # noqa: E402
from flashtex.hashgrid import HashGridField  # noqa: E402
from flashtex.mesh import Mesh, normalize_mesh, weld_vertices  # noqa: E402
from flashtex.optimize import AlbedoSmoothnessTerm, OptimizeConfig, ReconstructionTerm, optimize_field  # noqa: E402
from flashtex.procedural import ProceduralField  # noqa: E402
from flashtex.raster import rasterize  # noqa: E402
from flashtex.render import RenderMesh, material_from_field, material_from_maps, shade_surface, surface  # noqa: E402
from flashtex.samples import vase_mesh  # noqa: E402
from flashtex.uv_raster import rasterize_uv  # noqa: E402


def _mesh(parts: list[trimesh.Trimesh], name: str) -> Mesh:
    v = np.concatenate([p.vertices for p in parts])
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    f = np.concatenate([p.faces + o for p, o in zip(parts, offsets, strict=True)])
    v, f, _, _ = weld_vertices(v, f)
    v, to_world = normalize_mesh(v)
    return Mesh(v, f, None, to_world, name)


def benchmark_cases() -> list[tuple[Mesh, ProceduralField]]:
    """Concave and self-occluding shapes with thin parts, each with its own known material."""
    chain = []
    for k in range(3):
        t = trimesh.creation.torus(0.5, 0.12, major_sections=48, minor_sections=16)
        if k % 2:
            t.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
        t.apply_translation([0.75 * (k - 1), 0, 0])
        chain.append(t)
    cap = trimesh.creation.icosphere(3, radius=0.6)
    keep = cap.vertices[cap.faces].mean(axis=1)[:, 2] > 0.1  # an open dome: a thin shell
    cap = trimesh.Trimesh(cap.vertices, cap.faces[keep], process=False)
    stem = trimesh.creation.cylinder(0.12, 1.0, sections=32)
    stem.apply_translation([0, 0, -0.3])
    mushroom = [stem, cap]
    mush = _mesh(mushroom, "mushroom")
    mush = Mesh(
        mush.v_pos @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float32).T,
        mush.t_pos_idx,
        None,
        mush.to_world,
        "mushroom",
    )  # stand it up (+Z -> +Y)
    return [
        (vase_mesh(), ProceduralField("stripes", 5.0, roughness=0.35, metallic=0.0)),
        (_mesh(chain, "chain"), ProceduralField("checker", 3.0, roughness=0.5, metallic=0.7)),
        (mush, ProceduralField("position", roughness=0.6, metallic=0.2)),
    ]


def held_out_cameras():
    az = [22.5 + 45.0 * k for k in range(8)]
    el = [20.0 if k % 2 == 0 else -10.0 for k in range(8)]
    return orbit_cameras(az, el, 5.0, 30.0)


def back_project(mesh: Mesh, refs: torch.Tensor, cams, res: int, tex: int) -> TextureMaps:
    """Texel colour from the reference view that sees its surface point most head-on."""
    raster = rasterize_uv(mesh.v_uv, mesh.t_pos_idx, tex)
    pts = torch.from_numpy(surface_points(mesh.v_pos, mesh.t_pos_idx, raster.face, raster.bary))
    tri = mesh.v_pos[mesh.t_pos_idx[raster.face]]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn = torch.from_numpy(fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-12)).float()
    vis = rasterize(torch.from_numpy(mesh.v_pos), torch.from_numpy(mesh.t_pos_idx), cams, res, res)
    best = torch.full((len(pts),), -1.0)
    colour = torch.zeros(len(pts), 3)
    xy, depth = cams.project(pts, res, res)
    for k in range(len(cams)):
        j, i = xy[k, :, 0].floor().long(), xy[k, :, 1].floor().long()
        inside = (j >= 0) & (j < res) & (i >= 0) & (i < res)
        j, i = j.clamp(0, res - 1), i.clamp(0, res - 1)
        seen = inside & (vis.face[k, i, j] >= 0) & ((vis.depth[k, i, j] - depth[k]).abs() < 2e-2)
        view = torch.nn.functional.normalize(cams.eye[k] - pts, dim=-1)
        facing = (fn * view).sum(-1).abs()
        take = seen & (facing > best)
        best = torch.where(take, facing, best)
        colour[take] = refs[k, i[take], j[take]]
    values = torch.zeros(tex * tex, 3)
    ok = best >= 0
    values[torch.from_numpy(raster.texel)[ok]] = torch.from_numpy(srgb_to_linear(colour[ok].numpy())).float()
    mask = torch.zeros(tex * tex, dtype=torch.bool)
    mask[torch.from_numpy(raster.texel)[ok]] = True
    albedo = fill_gutters(values.view(tex, tex, 3), mask.view(tex, tex)).numpy()
    flat = np.zeros((tex, tex, 3), np.float32)
    flat[..., 2] = 1.0
    return TextureMaps(
        albedo,
        np.full((tex, tex, 1), 0.5, np.float32),
        np.zeros((tex, tex, 1), np.float32),
        flat,
        raster.mask(),
    )


def psnr_ssim(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor) -> tuple[float, float]:
    import kornia

    mse = ((a - b) ** 2)[mask].mean().item()
    psnr = 10 * math.log10(1.0 / max(mse, 1e-12))
    m = mask[..., None].float()
    s = kornia.metrics.ssim((a * m).permute(0, 3, 1, 2), (b * m).permute(0, 3, 1, 2), 11)
    w = mask[:, None].float().expand_as(s)
    return psnr, float((s * w).sum() / w.sum())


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
        )
        blender_fidelity.print_table(blender_fidelity.run(settings, back_project), settings)
        return
    train_light = EnvironmentLight(studio_environment())
    other_light = EnvironmentLight(outdoor_environment())
    cams, held = canonical_cameras(), held_out_cameras()
    R = args.resolution
    rows = []
    for mesh, truth in benchmark_cases():
        if args.only and mesh.name != args.only:
            continue
        t0 = time.perf_counter()
        mesh = ensure_uv(mesh, "auto", args.texture)
        rm = RenderMesh.from_mesh(mesh)
        refs = reference_views(rm, truth, cams, train_light, R)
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
