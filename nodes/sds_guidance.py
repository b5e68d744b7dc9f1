"""FlashTex SDSGuidance: the diffusion side of stage 2 (model, conditioning, ControlNet, encoder,
CFG, noise range, ControlNet strength schedule) as one socket for SDSOptimize. The numbers are the
library's declarations (SDSConfig)."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.stage2.sds import SDSConfig
from ._common import CATEGORY, SDS_GUIDANCE, node_errors
from ._inputs import finite_numbers
from ._settings import from_widgets, setting_inputs
from ._stage2 import guidance_recipe
from ._stage2_inputs import GUIDANCE_SETTINGS, guidance_sockets

NAME = "FlashTex SDSGuidance"


class SDSGuidance(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexSDSGuidance",
            display_name=NAME,
            category=CATEGORY,
            description="Score distillation for SDSOptimize: after the warm-up, every other step renders "
            "random views under a turned light and the model (with the ControlNet re-rendered per view) "
            "pulls them towards the prompt. Defaults are the paper's.",
            inputs=[*guidance_sockets(), *setting_inputs(SDSConfig, GUIDANCE_SETTINGS)],
            outputs=[SDS_GUIDANCE.Output("guidance", display_name="guidance")],
        )

    @classmethod
    @finite_numbers
    def execute(cls, model, positive, negative, vae, sds_control=None, **widgets) -> io.NodeOutput:
        with node_errors(NAME):
            knobs = from_widgets(SDSConfig, widgets)
            return io.NodeOutput(guidance_recipe(model, positive, negative, vae, sds_control, **knobs))
