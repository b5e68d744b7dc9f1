"""FlashTex EnvironmentLight: a built-in or HDR/EXR lat-long environment -> FLASHTEX_LIGHT."""

from __future__ import annotations

import folder_paths
from comfy_api.latest import io

from ..flashtex.core.paths import list_files, resolve_inside
from ..flashtex.light.builtin import load_environment, outdoor_environment, studio_environment
from ..flashtex.light.prefiltered import EnvironmentLight
from ._common import CATEGORY, LIGHT, input_file_digest, node_errors
from ._inputs import finite_numbers

NAME = "FlashTex EnvironmentLight"
BUILT_IN = {"built-in: studio": studio_environment, "built-in: outdoor": outdoor_environment}
HDR_EXTENSIONS = (".hdr", ".exr")


class EnvironmentLightNode(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        files = list_files(folder_paths.get_input_directory(), HDR_EXTENSIONS)
        return io.Schema(
            node_id="FlashTexEnvironmentLight",
            display_name=NAME,
            category=CATEGORY,
            description="Image-based light for rendering: a built-in studio or outdoor sky, or a lat-long "
            "HDR/EXR from the input folder, prefiltered for split-sum PBR shading.",
            inputs=[
                io.Combo.Input(
                    "environment",
                    options=[*BUILT_IN, *files],
                    default="built-in: studio",
                    upload=io.UploadType.model,
                    tooltip="Built-in, or a 2:1 .hdr/.exr in input/ (centre +X, as Blender, three.js).",
                ),
                io.Float.Input(
                    "rotation_deg",
                    default=0.0,
                    min=-360.0,
                    max=360.0,
                    step=1.0,
                    tooltip="Turn the environment about the up axis (+Y), counter-clockwise seen from above.",
                ),
                io.Float.Input(
                    "intensity",
                    tooltip="Multiplies the light's brightness (exposure of the environment).",
                    default=1.0,
                    min=0.0,
                    max=100.0,
                    step=0.05,
                ),
            ],
            outputs=[LIGHT.Output("light", display_name="light")],
        )

    @classmethod
    def fingerprint_inputs(cls, environment: str, **kwargs) -> str:
        if environment in BUILT_IN:
            return environment
        return input_file_digest(environment)

    @classmethod
    @finite_numbers
    def execute(cls, environment: str, rotation_deg: float, intensity: float) -> io.NodeOutput:
        with node_errors(NAME):
            if environment in BUILT_IN:
                image = BUILT_IN[environment]()
            else:
                image = load_environment(resolve_inside(folder_paths.get_input_directory(), environment))
            light = EnvironmentLight(image, intensity=intensity, rotation_deg=rotation_deg)
        return io.NodeOutput(light)
