"""FlashTex GridSplit / GridCombine: a multi-view sheet <-> a batch of views."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.render.sheet import combine_grid, split_grid
from ._common import CATEGORY, node_errors


class GridSplit(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexGridSplit",
            display_name="FlashTex GridSplit",
            category=CATEGORY,
            description="Cut each image into rows x cols tiles, row-major (2x2: front, back, left, right).",
            inputs=[
                io.Image.Input(
                    "image", tooltip="A multi-view sheet (e.g. the 2x2 reference sheet from VAEDecode)."
                ),
                io.Int.Input("rows", tooltip="Rows of the sheet.", default=2, min=1, max=8),
                io.Int.Input("cols", tooltip="Columns of the sheet.", default=2, min=1, max=8),
            ],
            outputs=[io.Image.Output("views", display_name="views")],
        )

    @classmethod
    def execute(cls, image, rows: int, cols: int) -> io.NodeOutput:
        with node_errors("FlashTex GridSplit"):
            return io.NodeOutput(split_grid(image, rows, cols))


class GridCombine(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexGridCombine",
            display_name="FlashTex GridCombine",
            category=CATEGORY,
            description="Tile a batch of rows x cols views back into one sheet per group.",
            inputs=[
                io.Image.Input("views", tooltip="A batch of views, row-major."),
                io.Int.Input("rows", tooltip="Rows of the sheet to make.", default=2, min=1, max=8),
                io.Int.Input("cols", tooltip="Columns of the sheet to make.", default=2, min=1, max=8),
            ],
            outputs=[io.Image.Output("image", display_name="image")],
        )

    @classmethod
    def execute(cls, views, rows: int, cols: int) -> io.NodeOutput:
        with node_errors("FlashTex GridCombine"):
            return io.NodeOutput(combine_grid(views, rows, cols))
