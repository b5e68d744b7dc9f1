"""FlashTex SDSOptimize (legacy): the single-node stage 2 of earlier releases, kept so saved graphs
still open and run. It declares nothing of its own: its inputs are SDSOptimize's, SDSGuidance's and
Stage2Settings' (the library's setting declarations), in the order its saved graphs keep them,
and it runs the same recipe."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.stage2.config import OptimizeConfig
from ..flashtex.stage2.sds import SDSConfig, view_prompts
from ._common import CATEGORY, MESH, TEXTURE, node_errors
from ._guidance import encode_view_prompts
from ._inputs import finite_numbers
from ._settings import from_widgets, setting_inputs
from ._stage2 import Stage2Settings, guidance_recipe, run_stage2
from ._stage2_inputs import (
    GUIDANCE_SETTINGS,
    camera_sockets,
    guidance_sockets,
    stage2_sockets,
    view_prompt_inputs,
)

NAME = "FlashTex SDSOptimize (legacy)"
# Saved graphs keep widget values by position: these orders are the node's file format.
FIRST = ("iterations", "resolution", "lr", "lambda_recon", "lambda_reg", "lambda_metallic_binary",
         "lambda_roughness_smooth", "lambda_bump", "occlusion", "jitter_deg", "seed")  # fmt: skip
LAST = ("warmup", "pixel_jitter", "lambda_fill")
REQUIRED = ("iterations", "resolution", "lr", "lambda_recon", "lambda_reg", "jitter_deg", "seed")


class SDSOptimizeLegacy(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexSDSOptimize",
            display_name=NAME,
            category=CATEGORY,
            is_deprecated=True,
            description="Deprecated: SDSOptimize with SDSGuidance and Stage2Settings is the same run. "
            "Stage 2: optimise a copy of the texture so renders at the reference views match the "
            "reference images. With a model, positive, negative and vae connected, steps after the warm-up "
            "alternate with score distillation at random views under a randomly turned light. The mesh "
            "output carries the UVs the bump was trained on: wire it into BakeUV.",
            inputs=[
                *stage2_sockets(),
                *setting_inputs(OptimizeConfig, FIRST, optional=set(FIRST) - set(REQUIRED)),
                *camera_sockets(),
                *guidance_sockets(optional=True),
                *view_prompt_inputs(),
                *setting_inputs(SDSConfig, GUIDANCE_SETTINGS, optional=GUIDANCE_SETTINGS),
                *setting_inputs(OptimizeConfig, LAST, optional=LAST),
            ],
            outputs=[
                TEXTURE.Output("trained_texture", display_name="trained_texture"),
                MESH.Output("mesh_with_uv", display_name="mesh_with_uv"),
            ],
        )

    @classmethod
    @finite_numbers
    def execute(cls, mesh, texture, reference_views, views=None, light=None, **widgets) -> io.NodeOutput:
        with node_errors(NAME):
            config = from_widgets(OptimizeConfig, widgets)
            run = [config.pop(k) for k in ("iterations", "resolution", "seed")]
            guidance = None
            if widgets.get("model") is not None:
                guidance = _guidance(widgets, from_widgets(SDSConfig, widgets))
            trained, uv_mesh = run_stage2(
                mesh, texture, reference_views, *run, views, light, guidance, Stage2Settings(config), NAME
            )
        return io.NodeOutput(trained, uv_mesh)


def _guidance(widgets: dict, knobs: dict):
    """The recipe of the connected diffusion model's guidance (ValueError naming the fix)."""
    model, positive, negative, vae = (widgets.get(k) for k in ("model", "positive", "negative", "vae"))
    if positive is None or negative is None or vae is None:
        raise ValueError("with a model connected, connect positive, negative and vae too")
    clip, prompt = widgets.get("clip"), widgets.get("prompt") or ""
    views = encode_view_prompts(clip, view_prompts(prompt)) if clip is not None and prompt.strip() else None
    return guidance_recipe(model, positive, negative, vae, widgets.get("sds_control"), views, **knobs)
