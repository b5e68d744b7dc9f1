"""FlashTex Stage2Settings: the rarely changed settings of SDSOptimize (learning rate, loss weights,
jitters, fill, priors, occlusion, warm-up) as one socket; SDSOptimize without it uses these defaults."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.stage2.config import SPECULAR_MODELS, OptimizeConfig
from ._common import CATEGORY, STAGE2_SETTINGS
from ._inputs import finite_numbers
from ._stage2 import PIXELS_PER_STEP, WARMUP, Stage2Settings

NAME = "FlashTex Stage2Settings"
D = OptimizeConfig()


def _weight(name: str, tooltip: str, high: float = 1e4) -> io.Float.Input:
    return io.Float.Input(name, default=getattr(D, name), min=0.0, max=high, tooltip=tooltip)


class Stage2SettingsNode(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexStage2Settings",
            display_name=NAME,
            category=CATEGORY,
            description="Settings of SDSOptimize beyond iterations, resolution and seed. The defaults are "
            "the paper's and this pack's measured ones; the reference-images workflow turns occlusion on "
            "and orbit jitter off.",
            inputs=[
                io.Float.Input(
                    "lr", default=D.lr, min=1e-5, max=1.0, step=0.001, tooltip="Adam learning rate."
                ),
                _weight("lambda_recon", "Weight of the reference-view loss (paper: 1000).", 1e5),
                _weight("lambda_reg", "Weight of the albedo smoothness regulariser (paper: 10).", 1e5),
                _weight("lambda_metallic_binary", "Pulls metallic to 0 or 1 (dark paint or dull metal?)."),
                _weight("lambda_roughness_smooth", "Keeps roughness smooth over the surface."),
                _weight("lambda_bump", "Keeps the normal map flat where the references ask for no relief."),
                _weight(
                    "lambda_fill",
                    "Paints what no reference view sees like the nearest surface a view sees; with SDS "
                    "only in the warm-up (then SDS paints it). 0: leave it as the field starts.",
                ),
                io.Boolean.Input(
                    "occlusion",
                    default=D.occlusion,
                    tooltip="Shadows in the reconstruction: on for path-traced or photographed references, "
                    "so their contact shadows stay out of the albedo; off for LightControlNet's sheets.",
                ),
                io.Float.Input(
                    "jitter_deg",
                    default=D.jitter_deg,
                    min=0.0,
                    max=10.0,
                    step=0.1,
                    tooltip="Random orbit of the reference cameras, degrees: absorbs generated views' "
                    "misalignment; 0 for exact renders or photos at the views.",
                ),
                io.Float.Input(
                    "pixel_jitter",
                    default=D.pixel_jitter,
                    min=0.0,
                    max=4.0,
                    step=0.1,
                    tooltip="Random shift within each pixel, pixels: fits each whole pixel, not its centre.",
                ),
                io.Combo.Input(
                    "pixels_per_step",
                    options=list(PIXELS_PER_STEP),
                    default="auto",
                    optional=True,  # graphs saved before it was added still validate
                    tooltip="Share of the reference views' pixels a step shades, in random tiles (every "
                    "pixel is fitted over the run). auto: on the CPU a quarter up to 512^2 (a step then "
                    "costs about a quarter), less for larger views (1024^2: an eighth); all on a GPU, where "
                    "every pixel costs little.",
                ),
                io.Combo.Input(
                    "specular",
                    options=list(SPECULAR_MODELS),
                    default=D.specular,
                    optional=True,  # graphs saved before it was added still validate
                    tooltip="The reconstruction's specular. split_sum: the sky along the mirror direction. "
                    "sampled (experimental): also the parts of the mesh each pixel's reflection sees, lit as "
                    "the reference views show them; it renders metal next to other parts closer to a path "
                    "tracer, but fits metals worse so far (docs/benchmarks.md, Metals).",
                ),
                io.Int.Input(
                    "warmup",
                    default=WARMUP,
                    min=0,
                    max=10000,
                    tooltip="Reconstruction-only steps before SDS.",
                ),
            ],
            outputs=[STAGE2_SETTINGS.Output("settings", display_name="settings")],
        )

    @classmethod
    @finite_numbers
    def execute(cls, warmup: int, pixels_per_step: str = "auto", **config) -> io.NodeOutput:
        return io.NodeOutput(Stage2Settings(config, warmup, PIXELS_PER_STEP[pixels_per_step]))
