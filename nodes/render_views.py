"""FlashTex RenderViews: a texture rendered on the mesh at the reference views -> images and a sheet."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.core.budget import images_bytes
from ..flashtex.light.builtin import default_light
from ..flashtex.render.cameras import canonical_cameras
from ..flashtex.render.gbuffer import RenderMesh, render_views
from ..flashtex.render.sheet import combine_grid
from ..flashtex.texture.field import field_on
from ._common import CATEGORY, LIGHT, MESH, TEXTURE, VIEWS, keep_device, node_errors, work_device
from ._inputs import check_memory

NAME = "FlashTex RenderViews"


class RenderViews(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexRenderViews",
            display_name=NAME,
            category=CATEGORY,
            description="Render a texture (ProceduralTexture, HashGridTexture or a trained one) on the mesh "
            "at the views under the light: sample reference views to try the reference-images workflow "
            "with no images of your own, or a look at a trained texture from the reference cameras.",
            inputs=[
                MESH.Input("mesh", tooltip="From LoadMesh."),
                TEXTURE.Input("texture", tooltip="A texture field."),
                io.Int.Input("tile_size", default=512, min=64, max=2048, step=64, tooltip="Pixels per view."),
                io.Int.Input("grid_rows", default=2, min=1, max=8, tooltip="Rows of the sheet output."),
                VIEWS.Input("views", optional=True, tooltip="Default: the four FlashTex reference views."),
                LIGHT.Input("light", optional=True, tooltip="Default: the built-in studio environment."),
            ],
            outputs=[
                io.Image.Output("images", display_name="views", tooltip="One image per view."),
                io.Image.Output("sheet", display_name="sheet", tooltip="The views tiled row by row."),
            ],
        )

    @classmethod
    def execute(cls, mesh, texture, tile_size: int, grid_rows: int, views=None, light=None) -> io.NodeOutput:
        with node_errors(NAME), work_device() as device:
            views = views if views is not None else canonical_cameras()
            if len(views) % grid_rows:
                raise ValueError(f"{len(views)} views do not fill {grid_rows} rows; change grid_rows")
            need = 24 * images_bytes(len(views), tile_size, tile_size)  # the surface buffers per pixel
            check_memory(device, f"{len(views)} views at {tile_size}x{tile_size}", need, 0, "tile_size")
            light = (light if light is not None else default_light()).to(device)
            rm = RenderMesh.from_mesh(mesh, device)
            images = render_views(rm, field_on(texture, device), views.to(device), light, tile_size)
            images = images.to(keep_device())
        return io.NodeOutput(images, combine_grid(images, grid_rows, len(views) // grid_rows))
