"""FlashTex Stage2Settings: the rarely changed settings of SDSOptimize (learning rate, loss weights,
jitters, fill, priors, occlusion, pixels a step, specular, warm-up, one material a part) as one
socket; SDSOptimize without it uses these defaults. The inputs are the library's declarations
(OptimizeConfig)."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.stage2.config import OptimizeConfig
from ._common import CATEGORY, STAGE2_SETTINGS
from ._inputs import finite_numbers
from ._settings import from_widgets, setting_inputs
from ._stage2 import Stage2Settings

NAME = "FlashTex Stage2Settings"
# In this order: saved graphs keep their widget values by position.
SETTINGS = (
    "lr", "lambda_recon", "lambda_reg", "lambda_metallic_binary", "lambda_roughness_smooth", "lambda_bump",
    "lambda_fill", "occlusion", "jitter_deg", "pixel_jitter", "pixel_fraction", "specular", "warmup",
    "lambda_parts",
)  # fmt: skip
# Optional: graphs saved before them still validate.
ADDED_LATER = ("pixel_fraction", "specular", "lambda_parts")


class Stage2SettingsNode(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexStage2Settings",
            display_name=NAME,
            category=CATEGORY,
            description="Settings of SDSOptimize beyond iterations, resolution and seed. The defaults are "
            "the paper's and this pack's measured ones; the reference-images workflow turns occlusion on, "
            "orbit jitter off and one material a part (lambda_parts) on.",
            inputs=setting_inputs(OptimizeConfig, SETTINGS, optional=ADDED_LATER),
            outputs=[STAGE2_SETTINGS.Output("settings", display_name="settings")],
        )

    @classmethod
    @finite_numbers
    def execute(cls, **widgets) -> io.NodeOutput:
        return io.NodeOutput(Stage2Settings(from_widgets(OptimizeConfig, widgets)))
