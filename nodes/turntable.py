"""FlashTex RenderTurntable: a texture or a baked result under a turning light -> IMAGE frames."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.core.budget import images_bytes, turntable_bytes
from ..flashtex.light.builtin import default_light
from ..flashtex.render.gbuffer import RenderMesh
from ..flashtex.render.turntable import ORBITS, render_turntable
from ._common import BAKED, CATEGORY, LIGHT, MESH, TEXTURE, keep_device, node_errors, progress, work_device
from ._inputs import check_memory, finite_numbers

NAME = "FlashTex RenderTurntable"
SUPERSAMPLE = 2


class RenderTurntable(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexRenderTurntable",
            display_name=NAME,
            category=CATEGORY,
            description="Relight preview: frames of the textured mesh as the light (or camera) turns; save "
            "them with SaveAnimatedWEBP. Highlights should move over a still texture: no baked-in light.",
            inputs=[
                io.Combo.Input(
                    "orbit",
                    tooltip="light: turn the environment (reveals baked-in light); camera: orbit; both.",
                    options=list(ORBITS),
                    default="light",
                ),
                io.Int.Input("frames", tooltip="Images over one full turn.", default=24, min=1, max=360),
                io.Int.Input(
                    "size", tooltip="Square frame size in pixels.", default=512, min=64, max=2048, step=64
                ),
                io.Float.Input(
                    "elevation_deg", tooltip="Camera elevation, degrees.", default=15.0, min=-89.0, max=89.0
                ),
                io.Float.Input(
                    "exposure",
                    tooltip="Brightness multiplier before the sRGB transfer.",
                    default=1.0,
                    min=0.01,
                    max=100.0,
                    step=0.05,
                ),
                BAKED.Input("baked", optional=True, tooltip="A BakeUV result (uses its UV maps)."),
                MESH.Input("mesh", optional=True, tooltip="With texture: the mesh the texture lives on."),
                TEXTURE.Input(
                    "texture", tooltip="A texture field (with mesh), instead of baked.", optional=True
                ),
                LIGHT.Input("light", optional=True, tooltip="Default: the built-in studio environment."),
            ],
            outputs=[io.Image.Output("images", display_name="images")],
        )

    @classmethod
    @finite_numbers
    def execute(
        cls, orbit, frames, size, elevation_deg, exposure, baked=None, mesh=None, texture=None, light=None
    ) -> io.NodeOutput:
        with node_errors(NAME), work_device() as device:
            if baked is None and (mesh is None or texture is None):
                raise ValueError("connect either baked, or both mesh and texture")
            need = turntable_bytes(frames, size, SUPERSAMPLE)
            task = f"{frames} frames at {size}x{size}"
            check_memory(device, task, need, images_bytes(frames, size, size), "frames or size")
            light = light if light is not None else default_light()
            source = baked.mesh if baked is not None else mesh
            images = render_turntable(
                RenderMesh.from_mesh(source, device),
                light.to(device),
                field=None if baked is not None else texture,
                maps=baked.maps if baked is not None else None,
                frames=frames,
                orbit=orbit,
                elevation_deg=elevation_deg,
                size=size,
                exposure=exposure,
                supersample=SUPERSAMPLE,
                on_frame=progress(frames),
            ).to(keep_device())
        return io.NodeOutput(images)
