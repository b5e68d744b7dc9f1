"""FlashTex RenderLightCondition: mesh + light + views -> the 2x2 light-conditioning sheet."""

from __future__ import annotations

import weakref

from comfy_api.latest import io

from ..flashtex.core.budget import condition_bytes, images_bytes
from ..flashtex.light.builtin import default_light
from ..flashtex.render.cameras import canonical_cameras
from ..flashtex.render.condition import CONDITION_MODES, render_light_condition
from ..flashtex.render.gbuffer import RenderMesh
from ..flashtex.render.sheet import combine_grid
from ._common import CATEGORY, LIGHT, MESH, VIEWS, keep_device, node_errors, work_device
from ._inputs import check_memory

NAME = "FlashTex RenderLightCondition"
# The mode of each sheet this node made, by the tensor's identity (ComfyUI hands every consumer
# the same object): LightControlNetApply reads it instead of asking again. An entry goes with its
# tensor. (Tensors compare elementwise, so they cannot be dictionary keys themselves.)
_SHEETS: dict[int, tuple[weakref.ref, str]] = {}


def remember_mode(sheet, mode: str) -> None:
    key = id(sheet)
    _SHEETS[key] = (weakref.ref(sheet, lambda _, k=key: _SHEETS.pop(k, None)), mode)


def sheet_mode(image) -> str | None:
    """The mode RenderLightCondition rendered ``image`` in, or None for any other image."""
    entry = _SHEETS.get(id(image))
    return entry[1] if entry is not None and entry[0]() is image else None


class RenderLightCondition(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexRenderLightCondition",
            display_name=NAME,
            category=CATEGORY,
            description="Render each view with three preset materials (rough, half-metal, smooth metal) "
            "into R, G, B: the image LightControlNet expects. depth/normal modes feed stock ControlNets.",
            inputs=[
                MESH.Input("mesh", tooltip="From LoadMesh."),
                io.Combo.Input(
                    "mode",
                    options=list(CONDITION_MODES),
                    default="light",
                    tooltip="light: LightControlNet; depth: SD1.5 depth ControlNet (near bright); "
                    "normal: camera-space normals (red right, green up).",
                ),
                io.Int.Input(
                    "tile_size",
                    tooltip="Pixels per view (FlashTex: 512, a 1024x1024 sheet).",
                    default=512,
                    min=64,
                    max=2048,
                    step=64,
                ),
                io.Int.Input(
                    "grid_rows",
                    tooltip="Rows of the sheet; the views fill it row by row (4 views, 2 rows: a 2x2 sheet).",
                    default=2,
                    min=1,
                    max=8,
                ),
                io.Int.Input(
                    "supersample",
                    default=1,
                    min=1,
                    max=4,
                    tooltip="Edge anti-aliasing: render at this many times the size, then average.",
                ),
                LIGHT.Input("light", optional=True, tooltip="Default: the built-in studio environment."),
                VIEWS.Input("views", optional=True, tooltip="Default: the four FlashTex reference views."),
            ],
            outputs=[
                io.Image.Output("condition", display_name="condition"),
                VIEWS.Output("views_used", display_name="views_used"),
                LIGHT.Output("light_used", display_name="light_used"),
            ],
        )

    @classmethod
    def execute(
        cls, mesh, mode: str, tile_size: int, grid_rows: int, supersample: int, light=None, views=None
    ) -> io.NodeOutput:
        with node_errors(NAME), work_device() as device:
            views = views if views is not None else canonical_cameras()
            if len(views) % grid_rows:
                raise ValueError(
                    f"{len(views)} views do not fill a grid of {grid_rows} rows; "
                    "change grid_rows or the number of views"
                )
            need = condition_bytes(len(views), tile_size, supersample)
            task = f"{len(views)} views at {tile_size}x{tile_size} (supersample {supersample})"
            kept = images_bytes(len(views), tile_size, tile_size)
            check_memory(device, task, need, kept, "the number of views, tile_size or supersample")
            light = light if light is not None else default_light()
            tiles = render_light_condition(
                RenderMesh.from_mesh(mesh, device),
                views,
                light.to(device),
                tile_size,
                tile_size,
                mode=mode,
                supersample=supersample,
            )
            sheet = combine_grid(tiles, grid_rows, len(views) // grid_rows).to(keep_device())
            remember_mode(sheet, mode)
        return io.NodeOutput(sheet, views, light)
