"""FlashTex SDSOptimize: stage 2, the texture field trained on the reference views and, with an
SDSGuidance connected, score distillation at random views."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.stage2.config import OptimizeConfig
from ._common import CATEGORY, MESH, SDS_GUIDANCE, STAGE2_SETTINGS, TEXTURE, node_errors
from ._inputs import finite_numbers
from ._settings import setting_inputs
from ._stage2 import run_stage2
from ._stage2_inputs import camera_sockets, stage2_sockets

NAME = "FlashTex SDSOptimize"
RUN_SETTINGS = ("iterations", "resolution", "seed")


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
                *stage2_sockets(),
                io.Mask.Input(
                    "reference_masks",
                    optional=True,
                    tooltip="1 where a view shows the object (LoadReferenceViews' masks); none: every pixel "
                    "the mesh covers counts.",
                ),
                *camera_sockets(),
                SDS_GUIDANCE.Input("guidance", optional=True, tooltip="From SDSGuidance; none: views only."),
                STAGE2_SETTINGS.Input(
                    "settings", optional=True, tooltip="From Stage2Settings; none: defaults."
                ),
                *setting_inputs(OptimizeConfig, RUN_SETTINGS),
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
