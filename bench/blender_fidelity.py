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

import json
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from fidelity_cases import assets, back_project, display, held_out_cameras, map_errors, masked_psnr

from flashtex.light.builtin import load_environment, studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.load import load_mesh
from flashtex.render.cameras import Cameras, canonical_cameras
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.train import train_texture
from flashtex.texture.bake import BakedMesh, bake_field, ensure_uv, maps_from_mesh
from flashtex.texture.gltf import write_glb
from flashtex.texture.hashgrid import HashGridField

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


def write_exr(path: Path, image: np.ndarray) -> None:
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(image.shape[1], image.shape[0], image.shape[2], "float"))
    out.write_image(np.ascontiguousarray(image, dtype=np.float32))
    out.close()


def read_exr(path: str) -> np.ndarray:
    buf = oiio.ImageBuf(path)
    return buf.get_pixels(oiio.FLOAT).reshape(buf.spec().height, buf.spec().width, -1)


def blender_render(jobs: list[tuple[Path, Path, Cameras, int, str]], samples: int, work: Path) -> dict:
    """Render ``(glb, hdri, cameras, size, tag)`` jobs in one Blender process; returns
    ``{tag: (N, H, W, 4) linear RGBA}``."""
    renders, outs = [], {}
    for glb, hdri, cams, size, tag in jobs:
        outs[tag] = []
        for k in range(len(cams)):
            out = work / f"{tag}_{k}.exr"
            eye = cams.eye[k].tolist()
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
    job = work / f"job_{time.monotonic_ns()}.json"
    job.write_text(json.dumps({"samples": samples, "renders": renders}))
    subprocess.run(
        [str(BLENDER_PYTHON), str(REPO / "bench" / "blender_render.py"), str(job)],
        check=True,
        capture_output=True,
        text=True,
    )
    return {tag: np.stack([read_exr(str(p)) for p in paths]) for tag, paths in outs.items()}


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
        if mesh.name != settings.only and (settings.only or mesh.name == "chain-links"):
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
            HashGridField(),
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
        row["seconds"] = time.perf_counter() - t0
        rows.append(row)
        print(f"[{name}: {row['seconds']:.0f} s] {row}", flush=True)
    return rows


def print_table(rows: list[dict], settings: Settings) -> None:
    print(
        f"\nBlender Cycles ({settings.samples} spp, denoised) at {settings.held_out} held-out views, "
        f"{settings.resolution}^2; stage 2: {settings.iterations} iterations; maps {settings.texture}^2; "
        f"occlusion {'on' if settings.occlusion else 'off'}; jitter {settings.jitter_deg:g} deg, "
        f"{settings.pixel_jitter:g} px; fill {settings.fill:g}; seed {settings.seed}; "
        f"{settings.pixel_fraction:g} of the pixels a step"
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
