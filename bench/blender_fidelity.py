"""Fidelity against an independent renderer: Blender Cycles renders the ground truth and the
pack's results (``bench_fidelity.py --blender``).

Per asset (a hard-surface part, a dielectric vase, a chain with metal links), each with a known
material baked to UV maps and written as a GLB:

1. Cycles renders the GLB at the 4 canonical views under an HDRI (the pack's studio map written
   as an EXR): the reference images, as the reference-images workflow takes them.
2. The pack reconstructs from those: stage 2 (``train_texture``, reference views only, with
   shadows in the reconstruction and no orbit jitter, as the reference-images workflow has
   them; ``--occlusion off`` and ``--jitter 1`` change that) and the paper's back-projection
   baseline; both baked and written as GLBs.
3. Cycles renders ground truth, stage 2 and baseline at held-out views under the same HDRI and
   under the HDRI turned 90 degrees; masked PSNR (display sRGB, pixels Cycles covers fully).
4. Mean absolute error of the baked albedo (linear), roughness and metallic against the ground
   truth maps, texel by texel (the same UV layout: the asset's own UVs are kept).
5. The untouched GLB re-exported (LoadMesh -> MeshMaterial's maps -> ExportGLB) against itself.

Blender runs in its own environment (``scripts/setup_blender.sh``) through ``blender_render.py``.
"""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import torch
from fidelity_cases import (
    assets,
    back_project,
    display,
    held_out_cameras,
    map_errors,
    masked_psnr,
    metal_pixels,
    metallic_errors,
)

from flashtex.light.builtin import load_environment, studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.load import load_mesh
from flashtex.render.cameras import Cameras, canonical_cameras
from flashtex.render.gbuffer import RenderMesh, surface
from flashtex.render.occlusion import ShadowMaps, ViewOcclusion
from flashtex.render.sampled_specular import SampledSpecular, ViewRadiance, blocker_for
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.reconstruction import render_field
from flashtex.stage2.train import train_texture
from flashtex.texture.bake import BakedMesh, bake_field, ensure_uv, maps_from_mesh
from flashtex.texture.gltf import write_glb
from flashtex.texture.hashgrid import HashGridConfig, HashGridField

REPO = Path(__file__).resolve().parents[1]
BLENDER_PYTHON = REPO / ".venv-blender" / "bin" / "python"


@dataclass
class Settings:
    iterations: int = 400
    resolution: int = 256
    texture: int = 1024
    samples: int = 64
    held_out: int = 6
    only: str = ""
    priors: tuple[float, float, float] = (0.0, 0.0, 0.0)  # metallic binary, roughness smooth, bump
    occlusion: bool = True  # shadows in the reconstruction (OptimizeConfig.occlusion)
    jitter_deg: float = 0.0  # OptimizeConfig.jitter_deg, as the reference-images workflow has it
    pixel_jitter: float = 1.0  # OptimizeConfig.pixel_jitter
    seed: int = 0  # OptimizeConfig.seed
    fill: float = 10.0  # OptimizeConfig.lambda_fill
    pixel_fraction: float = 0.25  # OptimizeConfig.pixel_fraction: what the workflow uses on the CPU
    specular: str = "split_sum"  # OptimizeConfig.specular (the reference-images workflow's)
    ranges: str = "gltf"  # HashGridConfig.ranges (the reference-images workflow's)
    parts: float = 100.0  # OptimizeConfig.lambda_parts (the reference-images workflow's)
    ssim_weight: float = 0.2  # OptimizeConfig.ssim_weight (the split sum's: SPECULAR_SSIM)


def write_exr(path: Path, image: np.ndarray) -> None:
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(image.shape[1], image.shape[0], image.shape[2], "float"))
    out.write_image(np.ascontiguousarray(image, dtype=np.float32))
    out.close()


def read_exr(path: str) -> np.ndarray:
    buf = oiio.ImageBuf(path)
    return buf.get_pixels(oiio.FLOAT).reshape(buf.spec().height, buf.spec().width, -1)


CACHE = REPO / "bench" / "out" / "blender-cache"


def _digest(*parts: bytes) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(hashlib.sha256(p).digest())
    return h.hexdigest()[:32]


def blender_render(jobs: list[tuple[Path, Path, Cameras, int, str]], samples: int, work: Path) -> dict:
    """Render ``(glb, hdri, cameras, size, tag)`` jobs in one Blender process; returns
    ``{tag: (N, H, W, 4) linear RGBA}``.

    Each image is kept in ``bench/out/blender-cache`` under a digest of the GLB's bytes, the HDRI's pixels,
    the camera, size, samples and ``blender_render.py`` itself, so a rerun renders only what
    changed (the ground truth and the baseline stay; a new result is rendered).
    """
    CACHE.mkdir(parents=True, exist_ok=True)
    script = (REPO / "bench" / "blender_render.py").read_bytes()
    renders, outs = [], {}
    for glb, hdri, cams, size, tag in jobs:
        outs[tag] = []
        # The HDRI by its pixels: an EXR's header holds the time it was written.
        files = _digest(Path(glb).read_bytes(), read_exr(str(hdri)).tobytes(), script)
        for k in range(len(cams)):
            eye = cams.eye[k].tolist()
            key = _digest(files.encode(), json.dumps([eye, float(cams.fov_deg[k]), size, samples]).encode())
            out = CACHE / f"{key}.exr"
            if not out.exists():
                renders.append(
                    {
                        "glb": str(glb),
                        "hdri": str(hdri),
                        "out": str(out),
                        "eye": eye,
                        "fov_deg": float(cams.fov_deg[k]),
                        "size": size,
                    }
                )
            outs[tag].append(out)
    if renders:
        job = work / f"job_{time.monotonic_ns()}.json"
        job.write_text(json.dumps({"samples": samples, "renders": renders}))
        subprocess.run(
            [str(BLENDER_PYTHON), str(REPO / "bench" / "blender_render.py"), str(job)],
            check=True,
            capture_output=True,
            text=True,
        )
    return {tag: np.stack([read_exr(str(p)) for p in paths]) for tag, paths in outs.items()}


def pack_render(
    mesh,
    truth,
    cameras: Cameras,
    res: int,
    light: EnvironmentLight,
    cycles: np.ndarray,
    settings: Settings,
    refs: np.ndarray,
    draws: int = 16,
) -> np.ndarray:
    """The pack's own render of the true material at ``cameras``, (N, res, res, 4) linear RGBA: the
    reconstruction's forward model (with its shadows when ``settings.occlusion``; blocked
    directions see the mean radiance of Cycles' render ``cycles``, as stage 2 takes it from the
    references; with ``settings.specular == "sampled"`` the mesh in the way of the specular,
    lit by the reference views ``refs`` (4, res, res, 4) as stage 2 has them, the mean of
    ``draws`` draws). What stage 2 could reach at best: its ceiling."""
    rm = RenderMesh.from_mesh(mesh)
    with torch.no_grad():
        surf = surface(rm, cameras, res, res)
        covered = torch.from_numpy(cycles[..., 3] >= 0.999) & surf.mask
        indirect = torch.from_numpy(cycles[..., :3])[covered].mean(0).float()
        lit = light
        if settings.occlusion:
            shadows = ViewOcclusion(rm, cameras, res, light, indirect, surf=surf)
            lit = shadows.light_for(surf.points, surf.mask)
        if settings.specular == "sampled":
            ref_cams = canonical_cameras()
            ref_surf = surface(rm, ref_cams, res, res)
            linear = torch.from_numpy(refs[..., :3]).float()
            views = ViewRadiance(ref_cams, ref_surf.vis.depth, linear, linear[ref_surf.mask].mean(0))
            blocker = blocker_for(rm, lambda: ShadowMaps(rm))
            specular = SampledSpecular(light, blocker, views, OptimizeConfig().specular_samples)
            rgb = 0
            for i in range(draws):
                shift = torch.tensor([(i + 0.5) / draws, (i * 0.6180339887) % 1.0])
                rgb = rgb + render_field(truth, surf, lit, specular=specular, shift=shift)[0] / draws
        else:
            rgb, _ = render_field(truth, surf, lit)
    out = torch.zeros(*surf.mask.shape, 4)
    out[surf.mask] = torch.cat([rgb, torch.ones_like(rgb[:, :1])], 1)
    return out.numpy()


def run(settings: Settings) -> list[dict]:
    """The benchmark, with :func:`fidelity_cases.back_project` as the baseline."""
    if not BLENDER_PYTHON.exists():
        raise SystemExit("no Blender: run `bash scripts/setup_blender.sh` first (bpy in .venv-blender)")
    work = Path(tempfile.mkdtemp(prefix="flashtex-blender-"))
    env = studio_environment().numpy()
    hdri, turned = work / "studio.exr", work / "studio_turned.exr"
    write_exr(hdri, env)
    write_exr(turned, np.roll(env, env.shape[1] // 4, axis=1))  # the same light turned 90 degrees
    light = EnvironmentLight(load_environment(hdri))
    refs_cams, held = canonical_cameras(), held_out_cameras(settings.held_out, 25.0)
    R, rows = settings.resolution, []
    for mesh, truth in assets():
        if mesh.name != settings.only and (settings.only or mesh.name in ("chain-links", "metals")):
            continue
        t0 = time.perf_counter()
        name = mesh.name
        mesh = ensure_uv(mesh, "auto", settings.texture)
        truth_maps = bake_field(mesh, truth, settings.texture)
        truth_glb = Path(write_glb(BakedMesh(mesh, truth_maps), work / f"{name}_truth.glb"))
        refs = blender_render([(truth_glb, hdri, refs_cams, R, "refs")], settings.samples, work)["refs"]
        loaded = load_mesh(truth_glb)
        references = display(refs).float()
        result = train_texture(
            loaded,
            HashGridField(HashGridConfig(ranges=settings.ranges)),
            references,
            refs_cams,
            light,
            OptimizeConfig(
                iterations=settings.iterations,
                resolution=R,
                lambda_metallic_binary=settings.priors[0],
                lambda_roughness_smooth=settings.priors[1],
                lambda_bump=settings.priors[2],
                occlusion=settings.occlusion,
                jitter_deg=settings.jitter_deg,
                pixel_jitter=settings.pixel_jitter,
                seed=settings.seed,
                lambda_fill=settings.fill,
                pixel_fraction=settings.pixel_fraction,
                specular=settings.specular,
                lambda_parts=settings.parts,
                ssim_weight=settings.ssim_weight,
            ),
            warmup=settings.iterations,
        )
        ours_maps = bake_field(loaded, result.field, settings.texture)
        ours_glb = write_glb(BakedMesh(loaded, ours_maps), work / f"{name}_ours.glb")
        base_maps = back_project(loaded, references, refs_cams, R, settings.texture)
        base_glb = write_glb(BakedMesh(loaded, base_maps), work / f"{name}_base.glb")
        again_glb = write_glb(maps_from_mesh(loaded), work / f"{name}_again.glb")
        jobs = [
            (Path(g), h, held, R, f"{tag}_{lt}")
            for tag, g in (("truth", truth_glb), ("ours", ours_glb), ("base", base_glb))
            for lt, h in (("same", hdri), ("turned", turned))
        ]
        jobs.append((Path(again_glb), hdri, held, R, "again_same"))
        img = blender_render(jobs, settings.samples, work)
        row = {"asset": name, "faces": loaded.num_faces}
        for lt in ("same", "turned"):
            alpha = img[f"truth_{lt}"][..., 3]
            for tag in ("ours", "base"):
                row[f"{tag}_{lt}"] = masked_psnr(img[f"{tag}_{lt}"], img[f"truth_{lt}"], alpha)
        row["reexport"] = masked_psnr(img["again_same"], img["truth_same"], img["truth_same"][..., 3])
        row["mae"] = map_errors(ours_maps, truth_maps)
        row["metallic_mae"] = metallic_errors(ours_maps, truth_maps)
        ceiling = pack_render(loaded, truth, held, R, light, img["truth_same"], settings, refs)
        alpha = img["truth_same"][..., 3]
        row["ceiling"] = masked_psnr(ceiling, img["truth_same"], alpha)
        metal = metal_pixels(loaded, truth, held, R)
        if metal.any():
            for part, region in (("metal", metal), ("rest", ~metal)):
                row[f"ours_same_{part}"] = masked_psnr(img["ours_same"], img["truth_same"], alpha, region)
                row[f"ours_turned_{part}"] = masked_psnr(
                    img["ours_turned"], img["truth_turned"], img["truth_turned"][..., 3], region
                )
                row[f"ceiling_{part}"] = masked_psnr(ceiling, img["truth_same"], alpha, region)
        row["seconds"] = time.perf_counter() - t0
        rows.append(row)
        print(f"[{name}: {row['seconds']:.0f} s] {row}", flush=True)
    return rows


def _cell(x: float, width: int, digits: int) -> str:
    """``x`` right-aligned in ``width`` with ``digits`` decimals, or "-" where it is nan (an asset
    without metal has no metal pixels to measure)."""
    return f"{'-':>{width}s}" if math.isnan(x) else f"{x:{width}.{digits}f}"


def print_table(rows: list[dict], settings: Settings) -> None:
    print(
        f"\nBlender Cycles ({settings.samples} spp, denoised) at {settings.held_out} held-out views, "
        f"{settings.resolution}^2; stage 2: {settings.iterations} iterations; maps {settings.texture}^2; "
        f"occlusion {'on' if settings.occlusion else 'off'}; jitter {settings.jitter_deg:g} deg, "
        f"{settings.pixel_jitter:g} px; fill {settings.fill:g}; seed {settings.seed}; "
        f"{settings.pixel_fraction:g} of the pixels a step; specular {settings.specular}; "
        f"ranges {settings.ranges}; parts {settings.parts:g}; SSIM {settings.ssim_weight:g}"
    )
    print("masked PSNR (dB, display sRGB) against Cycles' render of the ground-truth GLB")
    print(
        f"{'asset':13s} {'faces':>6s} {'ours same':>9s} {'ours turned':>11s} {'base same':>9s} "
        f"{'base turned':>11s} {'re-export':>9s} {'MAE alb':>7s} {'rough':>6s} {'metal':>6s} {'mean m':>6s}"
    )
    for r in rows:
        a, ro, me, mm = r["mae"]
        print(
            f"{r['asset']:13s} {r['faces']:6d} {r['ours_same']:9.2f} {r['ours_turned']:11.2f} "
            f"{r['base_same']:9.2f} {r['base_turned']:11.2f} {r['reexport']:9.2f} {a:7.3f} {ro:6.3f} "
            f"{me:6.3f} {mm:6.3f}"
        )
    print("\nthe pack's render of the true material (its ceiling), and metal parts against the rest")
    print(
        f"{'asset':13s} {'ceiling':>7s} {'metal':>6s} {'rest':>6s} | {'ours metal':>10s} {'rest':>6s} "
        f"{'turned metal':>12s} {'rest':>6s} | {'metallic MAE metal':>18s} {'dielectric':>10s}"
    )
    for r in rows:
        mm, md = r["metallic_mae"]
        parts = [r.get(k, float("nan")) for k in ("ceiling_metal", "ceiling_rest", "ours_same_metal",
                 "ours_same_rest", "ours_turned_metal", "ours_turned_rest")]  # fmt: skip
        widths = (6, 6, 10, 6, 12, 6)
        cells = [_cell(x, w, 2) for x, w in zip(parts, widths, strict=True)]
        print(
            f"{r['asset']:13s} {r['ceiling']:7.2f} {cells[0]} {cells[1]} | {cells[2]} {cells[3]} {cells[4]} "
            f"{cells[5]} | {_cell(mm, 18, 3)} {_cell(md, 10, 3)}"
        )
    out = REPO / "bench" / "out"
    out.mkdir(exist_ok=True)
    (out / f"blender_fidelity_{int(time.time())}.json").write_text(
        json.dumps({"settings": settings.__dict__, "rows": rows}, indent=1, default=str)
    )
