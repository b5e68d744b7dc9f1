"""FlashTex SDSGuidance: the diffusion side of stage 2 (model, conditioning, ControlNet, encoder,
CFG, noise range, ControlNet strength schedule) as one socket for SDSOptimize."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.stage2.sds import SDSConfig
from ._common import CATEGORY, CONTROL, SDS_GUIDANCE, node_errors
from ._inputs import finite_numbers
from ._stage2 import guidance_recipe

NAME = "FlashTex SDSGuidance"
S = SDSConfig()


class SDSGuidance(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        f = io.Float.Input
        return io.Schema(
            node_id="FlashTexSDSGuidance",
            display_name=NAME,
            category=CATEGORY,
            description="Score distillation for SDSOptimize: after the warm-up, every other step renders "
            "random views under a turned light and the model (with the ControlNet re-rendered per view) "
            "pulls them towards the prompt. Defaults are the paper's.",
            inputs=[
                io.Model.Input(
                    "model",
                    tooltip="The image MODEL (SD1.5, SDXL, SD3.5, FLUX.1, Z-Image, Qwen-Image, a fine-tune).",
                ),
                io.Conditioning.Input(
                    "positive", tooltip="From LightControlNetApply; FlashTex TextEncode adds view prompts."
                ),
                io.Conditioning.Input("negative", tooltip="From LightControlNetApply."),
                io.Vae.Input(
                    "vae",
                    tooltip="SDS encoder (gradients flow through it): TAESD (vae_approx) is far cheaper.",
                ),
                CONTROL.Input(
                    "sds_control", optional=True, tooltip="From LightControlNetApply: re-rendered per view."
                ),
                f(
                    "cfg",
                    default=50.0,
                    min=1.0,
                    max=200.0,
                    step=0.5,
                    tooltip="SDS guidance scale (paper: 50); 1 for guidance-distilled models (FLUX.1 [dev]: "
                    "set FluxGuidance).",
                ),
                f("lambda_sds", default=S.lambda_sds, min=0.0, max=1e4, tooltip="Weight of the SDS loss."),
                f(
                    "t_max",
                    default=S.t_max,
                    min=0.001,
                    max=0.999,
                    step=0.001,
                    tooltip="Noise at the first step.",
                ),
                f(
                    "t_min",
                    default=S.t_min,
                    min=0.001,
                    max=0.999,
                    step=0.001,
                    tooltip="Noise at the last step.",
                ),
                f(
                    "grad_clip",
                    default=S.grad_clip,
                    min=0.0,
                    max=10.0,
                    step=0.01,
                    tooltip="Elementwise bound of the SDS gradient on the latents (paper: 0.1); 0: none.",
                ),
                f(
                    "control_strength_start",
                    default=S.control_strength_start,
                    min=0.0,
                    max=2.0,
                    step=0.01,
                    tooltip="ControlNet strength at the first SDS step; it falls linearly to the end value.",
                ),
                f(
                    "control_strength_end",
                    default=S.control_strength_end,
                    min=0.0,
                    max=2.0,
                    step=0.01,
                    tooltip="ControlNet strength at the last SDS step (paper: 0).",
                ),
                io.Int.Input(
                    "batch_size", default=S.batch_size, min=1, max=16, tooltip="Views per SDS step."
                ),
            ],
            outputs=[SDS_GUIDANCE.Output("guidance", display_name="guidance")],
        )

    @classmethod
    @finite_numbers
    def execute(cls, model, positive, negative, vae, cfg, sds_control=None, **knobs) -> io.NodeOutput:
        with node_errors(NAME):
            return io.NodeOutput(guidance_recipe(model, positive, negative, vae, sds_control, cfg, **knobs))
