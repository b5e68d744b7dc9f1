"""FlashTex TextEncode: CLIPTextEncode that also carries the per-view prompts SDS uses."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.stage2.sds import view_prompts
from ._common import CATEGORY, node_errors
from ._guidance import encode_prompt

NAME = "FlashTex TextEncode"


class TextEncode(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexTextEncode",
            display_name=NAME,
            category=CATEGORY,
            description="Encode the prompt as CLIPTextEncode does, for stage 1 (KSampler). It also carries "
            "the prompt with ', front view' / ', side view' / ', back view' appended, which SDSGuidance "
            "gives each SDS view: the prompt is typed once.",
            inputs=[
                io.Clip.Input("clip", tooltip="From Load Checkpoint."),
                io.String.Input("text", multiline=True, dynamic_prompts=True, tooltip="The prompt."),
            ],
            outputs=[io.Conditioning.Output("conditioning", display_name="CONDITIONING")],
        )

    @classmethod
    def execute(cls, clip, text: str) -> io.NodeOutput:
        with node_errors(NAME):
            if clip is None:
                raise ValueError("no CLIP: the checkpoint has no text encoder; load one that has")
            return io.NodeOutput(encode_prompt(clip, text, view_prompts(text)))
