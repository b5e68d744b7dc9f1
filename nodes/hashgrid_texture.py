"""FlashTex HashGridTexture: a fresh, seeded hash-grid texture field -> FLASHTEX_TEXTURE."""

from __future__ import annotations

import torch
from comfy_api.latest import io

from ..flashtex.stage2.init_from_colors import fit_albedo, has_colours
from ..flashtex.texture.hashgrid import HashGridConfig, HashGridField
from ..flashtex.texture.ranges import RANGE_PRESETS
from ._common import CATEGORY, MESH, TEXTURE, keep_device, node_errors, progress, work_device
from ._inputs import finite_numbers

NAME = "FlashTex HashGridTexture"
D = HashGridConfig()


class HashGridTexture(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexHashGridTexture",
            display_name=NAME,
            category=CATEGORY,
            description="A multi-resolution hash grid + small MLP mapping surface points to albedo, "
            "metallic, roughness and bump; SDSOptimize trains a copy of it. Defaults are FlashTex's.",
            inputs=[
                io.Int.Input(
                    "levels",
                    tooltip="Resolution levels of the hash grid (FlashTex: 16).",
                    default=D.levels,
                    min=1,
                    max=32,
                ),
                io.Int.Input(
                    "features_per_level",
                    tooltip="Features stored per level and table entry (FlashTex: 2).",
                    default=D.features_per_level,
                    min=1,
                    max=8,
                ),
                io.Int.Input(
                    "log2_table_size",
                    default=D.log2_table_size,
                    min=8,
                    max=24,
                    tooltip="Hash table entries per level = 2^this (memory: 2^this x levels x 8 B).",
                ),
                io.Int.Input(
                    "base_resolution",
                    tooltip="Grid resolution of the coarsest level (FlashTex: 16).",
                    default=D.base_resolution,
                    min=2,
                    max=4096,
                ),
                io.Float.Input(
                    "per_level_scale",
                    tooltip="Resolution factor between levels (FlashTex: 1.447, up to ~4096).",
                    default=D.per_level_scale,
                    min=1.0,
                    max=4.0,
                    step=0.001,
                ),
                io.Int.Input("hidden", default=D.hidden, min=8, max=1024, tooltip="MLP hidden units."),
                io.Int.Input(
                    "seed",
                    tooltip="Seeds the initial weights: the same seed gives the same texture field.",
                    default=0,
                    min=0,
                    max=2**31 - 1,
                    control_after_generate=True,
                ),
                io.Combo.Input(
                    "ranges",
                    options=list(RANGE_PRESETS),
                    default=D.ranges,
                    optional=True,  # graphs saved before it was added still validate
                    tooltip="Output ranges. paper: albedo 0.03-0.8, metallic 0-0.9 (FlashTex; the text "
                    "workflows). gltf: albedo and metallic 0-1, what real metals need (copper, gold, "
                    "aluminium lie above 0.8); the reference-images workflow uses it with Stage2Settings' "
                    "lambda_parts, which keeps the dielectrics from drifting metallic (docs/benchmarks.md, "
                    "Metals).",
                ),
                MESH.Input(
                    "init_mesh",
                    optional=True,
                    tooltip="Start from this mesh's own texture or vertex colours (albedo only).",
                ),
                io.Int.Input(
                    "init_steps",
                    default=200,
                    optional=True,
                    min=1,
                    max=5000,
                    tooltip="Fitting steps when init_mesh is connected.",
                ),
            ],
            outputs=[TEXTURE.Output("texture", display_name="texture")],
        )

    @classmethod
    @finite_numbers
    def execute(
        cls,
        levels,
        features_per_level,
        log2_table_size,
        base_resolution,
        per_level_scale,
        hidden,
        seed,
        init_steps=200,
        init_mesh=None,
        ranges=D.ranges,
    ) -> io.NodeOutput:
        with node_errors(NAME):
            config = HashGridConfig(
                levels, features_per_level, log2_table_size, base_resolution, per_level_scale, hidden, seed,
                ranges,
            )  # fmt: skip
            field = HashGridField(config)
            if init_mesh is not None:
                if not has_colours(init_mesh):
                    raise ValueError(
                        "init_mesh has no texture or vertex colours; disconnect it to start blank"
                    )
                with torch.inference_mode(False), torch.enable_grad(), work_device() as device:
                    field, _ = fit_albedo(
                        field, init_mesh, init_steps, seed=seed, on_step=progress(init_steps), device=device
                    )
                    field = field.to(keep_device())
            return io.NodeOutput(field)
