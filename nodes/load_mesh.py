"""FlashTex LoadMesh: a mesh file from ComfyUI's input folder -> FLASHTEX_MESH."""

from __future__ import annotations

import logging

import folder_paths
from comfy_api.latest import io

from ..flashtex.core.budget import mesh_load_bytes
from ..flashtex.core.paths import list_files, resolve_inside
from ..flashtex.mesh.header import MESH_EXTENSIONS, count_faces
from ..flashtex.mesh.load import load_mesh
from ..flashtex.mesh.normalize import UP_AXES
from ..flashtex.mesh.vase import vase_mesh
from ..flashtex.texture.samples import textured_vase
from ._common import CATEGORY, MESH, input_file_digest, input_file_problem, node_errors
from ._inputs import check_memory, finite_numbers

NAME = "FlashTex LoadMesh"
# Meshes the pack builds itself, so a workflow opens ready to run on a fresh install.
BUILT_IN = {"built-in: vase": vase_mesh, "built-in: textured vase": textured_vase}
LOWER = "the mesh's triangle count (decimate it) or free memory"


class LoadMesh(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        files = list_files(folder_paths.get_input_directory(), MESH_EXTENSIONS)
        return io.Schema(
            node_id="FlashTexLoadMesh",
            display_name=NAME,
            category=CATEGORY,
            description="Load a GLB, glTF, OBJ, PLY or STL mesh from the input folder (input/3d too), "
            "flatten its scene, triangulate it and normalise it to a unit box. The export restores "
            "the original units and orientation. The built-in vase (plain, or textured with stripes) is a "
            "sample to try a workflow on.",
            inputs=[
                io.Combo.Input(
                    "mesh_file",
                    options=[*BUILT_IN, *files],
                    default="built-in: vase",
                    upload=io.UploadType.model,
                    tooltip="A mesh in ComfyUI's input folder (upload one with the button below, or drop "
                    "it on the canvas; a .zip download is unpacked into a folder and its mesh chosen), or "
                    "the built-in sample vase.",
                ),
                io.Combo.Input(
                    "up_axis",
                    options=list(UP_AXES),
                    default="+Y",
                    tooltip="The file's up axis: +Y for glTF, often +Z for STL/OBJ from CAD tools.",
                ),
                io.Int.Input(
                    "max_faces",
                    default=2_000_000,
                    min=1,
                    max=50_000_000,
                    tooltip="Refuse meshes with more triangles than this (decimate big scans first).",
                ),
                io.Float.Input(
                    "crease_angle_deg",
                    default=30.0,
                    min=0.0,
                    max=180.0,
                    step=1.0,
                    optional=True,
                    tooltip="For files without normals: edges sharper than this many degrees shade hard "
                    "(30 as Blender's auto smooth); 180 smooths everywhere. A file's own normals are kept.",
                ),
            ],
            outputs=[
                MESH.Output("mesh", display_name="mesh"),
                io.Int.Output("faces", display_name="faces"),
                io.Boolean.Output(
                    "has_uv",
                    display_name="has_uv",
                    tooltip="Whether the file's UVs were kept: every part needs them (a file where only "
                    "some parts have UVs is unwrapped whole, and the log says so). A glTF primitive's UVs "
                    "are the set its base colour reads, KHR_texture_transform applied.",
                ),
            ],
        )

    @classmethod
    def validate_inputs(cls, mesh_file: str) -> bool | str:
        # Only mesh_file: ComfyUI marks every input this takes when it refuses.
        if mesh_file in BUILT_IN:
            return True
        problem = input_file_problem(mesh_file)
        return True if problem is None else f"{NAME}: {problem}"

    @classmethod
    def fingerprint_inputs(cls, mesh_file: str, **kwargs) -> str:
        return mesh_file if mesh_file in BUILT_IN else input_file_digest(mesh_file)

    @classmethod
    @finite_numbers
    def execute(
        cls, mesh_file: str, up_axis: str, max_faces: int, crease_angle_deg: float = 30.0
    ) -> io.NodeOutput:
        with node_errors(NAME):
            if mesh_file in BUILT_IN:
                mesh = BUILT_IN[mesh_file]()
                return io.NodeOutput(mesh, mesh.num_faces, mesh.v_uv is not None)
            path = resolve_inside(folder_paths.get_input_directory(), mesh_file)
            faces = count_faces(path)
            if faces is not None and faces <= max_faces:  # over the limit: load_mesh says so
                check_memory("cpu", f"loading {faces} triangles", mesh_load_bytes(faces), 0, LOWER)
            mesh = load_mesh(path, up_axis, max_faces, crease_angle_deg)
        logging.info(f"{NAME}: {mesh_file}: {mesh.num_faces} triangles; UVs: {mesh.uv_source}")
        return io.NodeOutput(mesh, mesh.num_faces, mesh.v_uv is not None)
