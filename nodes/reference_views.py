"""FlashTex LoadReferenceViews: a sheet of your own views (and the rig they were made at) ->
views, masks and cameras for SDSOptimize."""

from __future__ import annotations

import folder_paths
import torch
from comfy_api.latest import io

from ..flashtex.core.paths import list_files, resolve_inside
from ..flashtex.render.reference_sheet import fit_cameras, load_sheet, reference_views, sample_sheet
from ..flashtex.render.rig import RIG_EXTENSIONS, read_rig
from ._common import CATEGORY, MESH, VIEWS, input_file_digest, input_file_problem, node_errors

NAME = "FlashTex LoadReferenceViews"
SAMPLE = "none: sample_views"
BUILT_IN = "built-in: vase views"
VIEWS_INPUT = "views input"
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".webp")


def _input(name: str) -> str:
    return resolve_inside(folder_paths.get_input_directory(), name)


class LoadReferenceViews(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        root = folder_paths.get_input_directory()
        return io.Schema(
            node_id="FlashTexLoadReferenceViews",
            display_name=NAME,
            category=CATEGORY,
            description="Your own reference views: a sheet of rows x cols views (renders, photos, "
            "paint-overs) from the input folder; its alpha marks what counts. The cameras are the views "
            "input, or a rig the views were made at (cameras.json or a glTF with cameras, from python -m "
            "flashtex views or Blender). With no sheet, sample_views pass through.",
            inputs=[
                io.Combo.Input(
                    "sheet",
                    options=[SAMPLE, BUILT_IN, *list_files(root, IMAGE_EXTENSIONS)],
                    default=SAMPLE,
                    upload=io.UploadType.model,  # the pack's own button (web/flashtex.js): into input/3d
                    tooltip="A PNG/JPEG/WebP sheet in input/ (alpha = mask; the button below uploads one); "
                    "the built-in vase views; or none: use sample_views.",
                ),
                io.Int.Input("rows", default=2, min=1, max=8, tooltip="Rows of views in the sheet."),
                io.Int.Input("cols", default=2, min=1, max=8, tooltip="Columns of views in the sheet."),
                io.Combo.Input(
                    "rig",
                    options=[VIEWS_INPUT, *list_files(root, RIG_EXTENSIONS)],
                    default=VIEWS_INPUT,
                    upload=io.UploadType.model,
                    tooltip="The views' cameras: the views input (default FlashTex's 4), or a rig in input/ "
                    "(cameras.json, or a .glb/.gltf with cameras, in the mesh file's frame).",
                ),
                MESH.Input("mesh", optional=True, tooltip="From LoadMesh: places a rig's cameras."),
                io.Image.Input("sample_views", optional=True, tooltip="Views used when sheet is none."),
                VIEWS.Input("views", optional=True, tooltip="Cameras without a rig (default FlashTex's 4)."),
            ],
            outputs=[
                io.Image.Output("images", display_name="views", tooltip="One image per view, row-major."),
                io.Mask.Output("masks", display_name="masks", tooltip="1 where a view shows the object."),
                VIEWS.Output("cameras", display_name="cameras", tooltip="The views' cameras."),
            ],
        )

    @classmethod
    def validate_inputs(cls, sheet: str, rig: str) -> bool | str:
        for what, name, keep in (("sheet", sheet, (SAMPLE, BUILT_IN)), ("rig", rig, (VIEWS_INPUT,))):
            if name not in keep and (problem := input_file_problem(name)) is not None:
                return f"{NAME}: {what}: {problem}"
        return True

    @classmethod
    def fingerprint_inputs(cls, sheet: str, rig: str, **kwargs) -> str:
        return "|".join(
            n if n in (SAMPLE, BUILT_IN, VIEWS_INPUT) else input_file_digest(n) for n in (sheet, rig)
        )

    @classmethod
    def execute(
        cls, sheet: str, rows: int, cols: int, rig: str, mesh=None, sample_views=None, views=None
    ) -> io.NodeOutput:
        with node_errors(NAME):
            source = repr(rig)
            rig = None if rig == VIEWS_INPUT else read_rig(_input(rig))
            if sheet == SAMPLE:
                if sample_views is None:
                    raise ValueError("sheet is none but sample_views is not connected; pick a sheet")
                masks = torch.ones(sample_views.shape[:-1])
                shape = tuple(masks.shape)
                out = sample_views, masks, fit_cameras(shape, rig, mesh, views, source, "sample_views")
            else:
                image = sample_sheet() if sheet == BUILT_IN else load_sheet(_input(sheet))
                out = reference_views(image, rows, cols, rig, mesh, views, source=source)
        return io.NodeOutput(*out)
