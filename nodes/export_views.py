"""FlashTex ExportViews: the cameras of the views, as files Blender and paint tools read (a view kit)."""

from __future__ import annotations

import os

import folder_paths
import torch
from comfy_api.latest import io

from ..flashtex.light.builtin import default_light
from ..flashtex.render.cameras import canonical_cameras
from ..flashtex.render.reference_sheet import load_sheet
from ..flashtex.render.view_kit import write_view_kit
from ._common import CATEGORY, LIGHT, MESH, VIEWS, node_errors, work_device

NAME = "FlashTex ExportViews"


class ExportViews(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexExportViews",
            display_name=NAME,
            category=CATEGORY,
            description="Write a view kit to the output folder: rig.glb (the mesh and one glTF camera per "
            "view, for Blender or three.js), cameras.json, the condition images (LightControlNet, depth, "
            "normals) and an empty sheet template to paint over. Views made at these cameras come back "
            "through LoadReferenceViews.",
            is_output_node=True,
            inputs=[
                MESH.Input("mesh", tooltip="From LoadMesh."),
                io.Int.Input("resolution", default=512, min=64, max=4096, step=64, tooltip="Pixels a view."),
                io.String.Input("filename_prefix", default="flashtex/views", tooltip="Folder under output/."),
                VIEWS.Input("views", optional=True, tooltip="Default: the four FlashTex reference views."),
                LIGHT.Input("light", optional=True, tooltip="Lights the LightControlNet sheet."),
            ],
            outputs=[
                io.String.Output("rig_path", display_name="rig_path", tooltip="rig.glb under output/."),
                io.Image.Output("light_sheet", display_name="light_sheet", tooltip="LightControlNet sheet."),
                io.Image.Output("template", display_name="template", tooltip="The empty sheet (RGBA)."),
            ],
        )

    @classmethod
    def execute(cls, mesh, resolution: int, filename_prefix: str, views=None, light=None) -> io.NodeOutput:
        with node_errors(NAME), work_device() as device:
            out_dir = folder_paths.get_output_directory()
            folder, name, counter, subfolder, _ = folder_paths.get_save_image_path(filename_prefix, out_dir)
            kit_name = f"{name}_{counter:05}_"
            light = (light if light is not None else default_light()).to(device)
            cams = views if views is not None else canonical_cameras()
            kit = write_view_kit(mesh, cams, os.path.join(folder, kit_name), light, resolution, device)
            sheets = [torch.from_numpy(load_sheet(kit.sheets[k]))[None] for k in ("light", "template")]
        sub = "/".join(p for p in (subfolder, kit_name) if p)
        ui = {"3d": [{"filename": "rig.glb", "subfolder": sub, "type": "output"}]}
        return io.NodeOutput(f"{sub}/rig.glb", *sheets, ui=ui)
