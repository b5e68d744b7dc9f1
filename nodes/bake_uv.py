"""FlashTex BakeUV: FLASHTEX_MESH + FLASHTEX_TEXTURE -> FLASHTEX_BAKED (UV layout + PBR maps)."""

from __future__ import annotations

import logging

import torch
from comfy_api.latest import io

from ..flashtex.core.budget import bake_bytes
from ..flashtex.texture.bake import UNWRAP_MODES, BakedMesh, bake_field, ensure_uv
from ._common import BAKED, CATEGORY, MESH, TEXTURE, node_errors, progress, work_device
from ._inputs import check_memory

NAME = "FlashTex BakeUV"


class BakeUV(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexBakeUV",
            display_name=NAME,
            category=CATEGORY,
            description="Unwrap the mesh with xatlas when it has no usable UVs, evaluate the texture at "
            "every texel's surface point, and fill the gutters between UV islands.",
            inputs=[
                MESH.Input("mesh", tooltip="The mesh_with_uv output of SDSOptimize (or LoadMesh)."),
                TEXTURE.Input("texture", tooltip="The trained texture (or a ProceduralTexture)."),
                io.Int.Input(
                    "resolution",
                    default=2048,
                    min=512,
                    max=4096,
                    step=256,
                    tooltip="Texture maps are resolution x resolution texels.",
                ),
                io.Combo.Input(
                    "unwrap",
                    options=list(UNWRAP_MODES),
                    default="auto",
                    tooltip="auto: keep the file's own UVs when they can hold a bake (finite, in one 0..1 "
                    "tile, charts not overlapping), else unwrap anew; always: unwrap anew with xatlas; "
                    "never: keep the file's UVs or stop with the reason.",
                ),
                io.Int.Input(
                    "unwrap_part_faces",
                    default=8000,
                    min=0,
                    max=10_000_000,
                    tooltip="Unwrap in spatial parts of at most this many faces (much faster on big "
                    "meshes); 0 = whole mesh in one xatlas call. Crashes are retried with smaller parts.",
                ),
            ],
            outputs=[BAKED.Output("baked", display_name="baked")],
        )

    @classmethod
    def execute(cls, mesh, texture, resolution: int, unwrap: str, unwrap_part_faces: int) -> io.NodeOutput:
        with node_errors(NAME), work_device() as device:
            if unwrap == "always" and isinstance(texture, torch.nn.Module):
                raise ValueError(
                    "a trained texture's bump is tied to the UVs it was trained on; set unwrap to 'auto' "
                    "and connect SDSOptimize's mesh_with_uv"
                )
            task = f"a bake at {resolution}x{resolution}"
            check_memory("cpu", task, bake_bytes(resolution), 0, "resolution")
            on_step = progress(1)
            uv_mesh = ensure_uv(mesh, unwrap, resolution, unwrap_part_faces)
            logging.info(f"{NAME}: baking {resolution}^2 on one UV set: {uv_mesh.uv_source}")
            maps = bake_field(uv_mesh, texture, resolution, device=device, on_step=on_step)
        return io.NodeOutput(BakedMesh(uv_mesh, maps))
