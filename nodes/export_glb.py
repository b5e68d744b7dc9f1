"""FlashTex ExportGLB: FLASHTEX_BAKED -> a PBR GLB in the output folder, shown as a 3D result."""

from __future__ import annotations

import os

import folder_paths
import torch
from comfy_api.latest import io

from ..flashtex.texture.gltf import encode_maps, write_glb
from ._common import BAKED, CATEGORY, node_errors

NAME = "FlashTex ExportGLB"


class ExportGLB(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexExportGLB",
            display_name=NAME,
            category=CATEGORY,
            description="Write a glTF 2.0 GLB with base colour, metallic-roughness and normal maps, in the "
            "mesh's original units and orientation. Outputs the path for Preview3D and the maps as images.",
            is_output_node=True,
            inputs=[
                BAKED.Input("baked", tooltip="From BakeUV or MeshMaterial."),
                io.String.Input(
                    "filename_prefix",
                    default="flashtex/mesh",
                    tooltip="Sub-folder and name under the output folder.",
                ),
            ],
            outputs=[
                io.String.Output(
                    "glb_path",
                    display_name="glb_path",
                    tooltip="Relative to the output folder (for Preview3D).",
                ),
                io.Image.Output("base_color", display_name="base_color", tooltip="sRGB albedo map."),
                io.Image.Output(
                    "metallic_roughness",
                    display_name="metallic_roughness",
                    tooltip="G = roughness, B = metallic (linear).",
                ),
                io.Image.Output(
                    "normal", display_name="normal", tooltip="Tangent-space normal map (OpenGL, green up)."
                ),
            ],
        )

    @classmethod
    def execute(cls, baked, filename_prefix: str) -> io.NodeOutput:
        with node_errors(NAME):
            out_dir = folder_paths.get_output_directory()
            folder, name, counter, subfolder, _ = folder_paths.get_save_image_path(filename_prefix, out_dir)
            filename = f"{name}_{counter:05}_.glb"
            write_glb(baked, os.path.join(folder, filename))
        images = [torch.from_numpy(img).float()[None] / 255.0 for img in encode_maps(baked).values()]
        rel = "/".join(p for p in (subfolder, filename) if p)
        ui = {"3d": [{"filename": filename, "subfolder": subfolder, "type": "output"}]}
        return io.NodeOutput(rel, *images, ui=ui)
