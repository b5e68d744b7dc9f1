"""FlashTex LightControlNetApply: a ControlNet with a light-conditioning (or depth) image, for
stage 1, plus what SDSOptimize needs to re-render the conditioning at every SDS view."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.render.condition import CONDITION_MODES
from ._common import CATEGORY, CONTROL, node_errors
from ._guidance import SDSControl, apply_controlnet
from ._inputs import finite_numbers
from .light_condition import sheet_mode

NAME = "FlashTex LightControlNetApply"
FROM_SHEET = "from the sheet"


def _mode(chosen: str, of_sheet: str | None) -> str:
    """The condition mode: the sheet's own, checked against an explicit choice."""
    if of_sheet is None:
        if chosen == FROM_SHEET:
            raise ValueError(
                "the image is not a RenderLightCondition sheet, so its mode cannot be read; set mode to "
                f"what it shows ({', '.join(CONDITION_MODES)})"
            )
        return chosen
    if chosen not in (FROM_SHEET, of_sheet):
        raise ValueError(
            f"mode is {chosen!r} but the image is RenderLightCondition's {of_sheet!r} sheet; set mode to "
            f"{FROM_SHEET!r} (or to {of_sheet!r}), or render the sheet in {chosen!r} mode"
        )
    return of_sheet


class LightControlNetApply(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexLightControlNetApply",
            display_name=NAME,
            category=CATEGORY,
            description="Apply a ControlNet (LightControlNet, or a stock depth/normal ControlNet) with the "
            "RenderLightCondition sheet to positive and negative conditioning, as Apply ControlNet does. "
            "The sds_control output lets SDSOptimize render a new conditioning image for every view.",
            inputs=[
                io.Conditioning.Input("positive", tooltip="The prompt's conditioning (CLIPTextEncode)."),
                io.Conditioning.Input("negative", tooltip="The negative prompt's conditioning."),
                io.ControlNet.Input(
                    "control_net",
                    tooltip="From Load ControlNet Model: LightControlNet (diffusers layout) or a depth one.",
                ),
                io.Image.Input("image", tooltip="The conditioning sheet from RenderLightCondition."),
                io.Combo.Input(
                    "mode",
                    options=[FROM_SHEET, *CONDITION_MODES],
                    default=FROM_SHEET,
                    tooltip="What the image shows; SDS renders the same kind per view. 'from the sheet' "
                    "reads it from RenderLightCondition's sheet. light: LightControlNet (relightable); "
                    "depth: depth ControlNet. For an image of your own, choose its mode.",
                ),
                io.Float.Input(
                    "strength",
                    tooltip="Stage-1 ControlNet strength (FlashTex: 1.0; depth variant 0.8).",
                    default=1.0,
                    min=0.0,
                    max=10.0,
                    step=0.01,
                ),
                io.Float.Input(
                    "start_percent",
                    tooltip="Fraction of the sampling steps at which the ControlNet starts acting.",
                    default=0.0,
                    min=0.0,
                    max=1.0,
                    step=0.001,
                ),
                io.Float.Input(
                    "end_percent",
                    tooltip="Fraction of the sampling steps at which it stops.",
                    default=1.0,
                    min=0.0,
                    max=1.0,
                    step=0.001,
                ),
                io.Vae.Input("vae", optional=True, tooltip="Only for ControlNets that need one."),
            ],
            outputs=[
                io.Conditioning.Output("positive_out", display_name="positive"),
                io.Conditioning.Output("negative_out", display_name="negative"),
                CONTROL.Output("sds_control", display_name="sds_control"),
            ],
        )

    @classmethod
    @finite_numbers
    def execute(
        cls, positive, negative, control_net, image, mode, strength, start_percent, end_percent, vae=None
    ) -> io.NodeOutput:
        with node_errors(NAME):
            if start_percent > end_percent:
                raise ValueError(f"start_percent ({start_percent}) is after end_percent ({end_percent})")
            mode = _mode(mode, sheet_mode(image))
            control = SDSControl(control_net, mode, vae)
            pos, neg = apply_controlnet(
                positive, negative, control, image, strength, (start_percent, end_percent)
            )
        return io.NodeOutput(pos, neg, control)
