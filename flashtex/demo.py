"""The bundled default job: texture the sample vase from 4 reference views, with no model.

The reference views are renders of a procedurally textured vase (known albedo, roughness and
metallic) at the canonical cameras under the built-in studio light, exactly what stage 1 would
hand to stage 2. Stage 2 then trains a hash-grid texture on them, which is baked and exported.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch

from .core.color import linear_to_display
from .light.builtin import default_light, outdoor_environment
from .light.prefiltered import EnvironmentLight
from .mesh.triangle_mesh import Mesh
from .mesh.vase import vase_mesh
from .render.cameras import canonical_cameras
from .render.gbuffer import RenderMesh, material_from_maps, render_views, shade_surface, surface
from .render.turntable import render_turntable
from .stage2.config import compose_recipe
from .stage2.train import train_texture
from .texture.bake import BakedMesh, bake_field, ensure_uv
from .texture.gltf import write_glb
from .texture.hashgrid import HashGridConfig, HashGridField
from .texture.procedural import ProceduralField


def run_demo(
    output: str,
    mesh: Mesh | None = None,
    iterations: int = 80,
    resolution: int = 256,
    texture_size: int = 1024,
    seed: int = 0,
    log: Callable[[str], None] = print,
    preview: str | None = None,
    device: torch.device | str = "cpu",
) -> dict:
    """Run the default job on ``device`` and write ``output`` (GLB). Returns timings and the losses.

    With ``preview`` (a path without extension) it also writes ``<preview>.png`` (the reference
    views above renders of the baked GLB at the same cameras under another light) and
    ``<preview>_relight.gif`` (the baked result, the outdoor light turning around it)."""
    t0 = time.perf_counter()
    mesh = ensure_uv(mesh or vase_mesh(), "auto", texture_size)
    rm = RenderMesh.from_mesh(mesh, device)
    light = default_light().to(device)
    cams = canonical_cameras()
    truth = ProceduralField("stripes", frequency=5.0, roughness=0.35, metallic=0.0)
    refs = render_views(rm, truth, cams, light, resolution)
    log(
        f"[flashtex] {mesh.name}: {mesh.num_faces} triangles, 4 reference views at {resolution}^2 on {device}"
    )
    # The views are exact renders, so no orbit jitter (as the reference-images workflow has it):
    # the cameras move only within the pixel, whose visibility a run rasterises once.
    config = compose_recipe(device, iterations=iterations, resolution=resolution, seed=seed, jitter_deg=0.0)
    field = HashGridField(HashGridConfig(seed=seed))

    def on_step(step: int, total: int, preview) -> None:
        if preview is not None:
            log(f"[flashtex] step {step}/{total}")

    result = train_texture(rm, field, refs, cams, light, config, device=device, on_step=on_step)
    recon = [r["recon"] for r in result.losses if "recon" in r]
    log(f"[flashtex] reconstruction loss {recon[0]:.3f} -> {recon[-1]:.3f}")
    maps = bake_field(mesh, result.field, texture_size)
    write_glb(BakedMesh(mesh, maps), output, extras={"flashtex": {"job": "demo", "iterations": iterations}})
    seconds = time.perf_counter() - t0
    log(f"[flashtex] wrote {output} in {seconds:.0f} s (optimisation {result.seconds:.0f} s)")
    if preview:
        write_preview(preview, RenderMesh.from_mesh(mesh), maps, refs, cams)
        log(f"[flashtex] wrote {preview}.png and {preview}_relight.gif")
    return {"seconds": seconds, "optimize_seconds": result.seconds, "losses": result.losses}


def write_preview(
    stem: str, mesh: RenderMesh, maps, references: torch.Tensor, cameras, size: int = 256
) -> None:
    """``<stem>.png``: references (top row) over the baked result at the same views under the
    outdoor light (bottom row); ``<stem>_relight.gif``: 24 frames of that light turning."""
    import numpy as np
    from PIL import Image

    light = EnvironmentLight(outdoor_environment())
    references = references.cpu()
    with torch.no_grad():
        surf = surface(mesh, cameras, size, size)
        relit = linear_to_display(shade_surface(surf, material_from_maps(maps, surf), light))
        refs = torch.nn.functional.interpolate(references.permute(0, 3, 1, 2), size=(size, size), mode="area")
        sheet = torch.cat([torch.cat(list(refs.permute(0, 2, 3, 1)), 1), torch.cat(list(relit), 1)], 0)
        frames = render_turntable(mesh, light, maps=maps, frames=24, size=size)

    def image(t: torch.Tensor):
        return Image.fromarray((t.clamp(0, 1).numpy() * 255 + 0.5).astype(np.uint8))

    image(sheet).save(f"{stem}.png")
    gif = [image(f) for f in frames]
    gif[0].save(f"{stem}_relight.gif", save_all=True, append_images=gif[1:], duration=83, loop=0)
