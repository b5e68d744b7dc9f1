"""FlashTex SDSOptimize: stage 2, the texture field trained on the reference views and, with an
SDSGuidance connected, score distillation at random views."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.stage2.config import OptimizeConfig
from ._common import CATEGORY, LIGHT, MESH, SDS_GUIDANCE, STAGE2_SETTINGS, TEXTURE, VIEWS, node_errors
from ._inputs import finite_numbers
from ._stage2 import run_stage2

NAME = "FlashTex SDSOptimize"
D = OptimizeConfig()


class SDSOptimize(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexSDSOptimizeV2",
            display_name=NAME,
            category=CATEGORY,
            description="Stage 2: train a copy of the texture so renders at the reference views match the "
            "reference images; with guidance connected, steps after the warm-up alternate with score "
            "distillation. settings holds the rest (Stage2Settings). The mesh output carries the UVs the "
            "bump was trained on: wire it into BakeUV.",
            inputs=[
                MESH.Input("mesh", tooltip="From LoadMesh."),
                TEXTURE.Input(
                    "texture", tooltip="From HashGridTexture (a copy is trained; it is unchanged)."
                ),
                io.Image.Input(
                    "reference_views",
                    tooltip="One image per view (LoadReferenceViews; GridSplit a sheet).",
                ),
                io.Mask.Input(
                    "reference_masks",
                    optional=True,
                    tooltip="1 where a view shows the object (LoadReferenceViews' masks); none: every pixel "
                    "the mesh covers counts.",
                ),
                VIEWS.Input("views", optional=True, tooltip="The views' cameras (default: FlashTex's 4)."),
                LIGHT.Input("light", optional=True, tooltip="The views' light (default: built-in studio)."),
                SDS_GUIDANCE.Input("guidance", optional=True, tooltip="From SDSGuidance; none: views only."),
                STAGE2_SETTINGS.Input(
                    "settings", optional=True, tooltip="From Stage2Settings; none: defaults."
                ),
                io.Int.Input(
                    "iterations", default=D.iterations, min=1, max=10000, tooltip="Steps (paper: 400)."
                ),
                io.Int.Input(
                    "resolution",
                    default=D.resolution,
                    min=64,
                    max=2048,
                    step=64,
                    tooltip="Render size per view while training (paper: 512).",
                ),
                io.Int.Input(
                    "seed",
                    default=0,
                    min=0,
                    max=2**31 - 1,
                    tooltip="Seeds views, light turns and noise: the same seed gives the same result on CPU.",
                ),
            ],
            outputs=[
                TEXTURE.Output("trained_texture", display_name="trained_texture"),
                MESH.Output("mesh_with_uv", display_name="mesh_with_uv"),
            ],
        )

    @classmethod
    @finite_numbers
    def execute(cls, mesh, texture, reference_views, iterations, resolution, seed, **parts) -> io.NodeOutput:
        with node_errors(NAME):
            run = (mesh, texture, reference_views, iterations, resolution, seed)
            trained, uv_mesh = run_stage2(*run, **parts, node=NAME)
        return io.NodeOutput(trained, uv_mesh)
