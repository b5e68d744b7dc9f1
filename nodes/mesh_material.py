"""FlashTex MeshMaterial: the loaded file's own PBR textures -> FLASHTEX_BAKED."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.texture.bake import maps_from_mesh
from ._common import BAKED, CATEGORY, MESH, node_errors, work_device

NAME = "FlashTex MeshMaterial"


class MeshMaterial(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexMeshMaterial",
            display_name=NAME,
            category=CATEGORY,
            description="The mesh file's own textures (base colour, glTF metallic-roughness, normal) as a "
            "baked result: relight an existing GLB with RenderTurntable, or re-export it with ExportGLB. "
            "Missing maps default to roughness 0.5, metallic 0, flat normals.",
            inputs=[
                MESH.Input("mesh", tooltip="From LoadMesh: a textured GLB/glTF (or a textured OBJ)."),
                io.Int.Input("max_resolution", default=4096, min=64, max=8192, tooltip="Largest map side."),
            ],
            outputs=[BAKED.Output("baked", display_name="baked")],
        )

    @classmethod
    def execute(cls, mesh, max_resolution: int) -> io.NodeOutput:
        with node_errors(NAME), work_device() as device:
            return io.NodeOutput(maps_from_mesh(mesh, max_resolution, device))
