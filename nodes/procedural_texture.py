"""FlashTex ProceduralTexture: an analytic test material field -> FLASHTEX_TEXTURE."""

from __future__ import annotations

from comfy_api.latest import io

from ..flashtex.texture.procedural import PATTERNS, ProceduralField
from ._common import CATEGORY, TEXTURE
from ._inputs import finite_numbers

NAME = "FlashTex ProceduralTexture"


class ProceduralTexture(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexProceduralTexture",
            display_name=NAME,
            category=CATEGORY,
            description="A closed-form material (colour from position, a 3D checker, stripes): "
            "checks a UV bake and export before a trained texture exists.",
            inputs=[
                io.Combo.Input(
                    "pattern",
                    tooltip="position: colour from the surface position; checker or stripes: test patterns.",
                    options=list(PATTERNS),
                    default="position",
                ),
                io.Float.Input(
                    "frequency",
                    default=4.0,
                    min=0.01,
                    max=1000.0,
                    step=0.01,
                    tooltip="Cells or bands per unit length (the mesh spans [-1, 1]).",
                ),
                io.Float.Input(
                    "roughness",
                    tooltip="GGX roughness of the pattern, 0 mirror to 1 matte.",
                    default=0.5,
                    min=0.0,
                    max=1.0,
                    step=0.01,
                ),
                io.Float.Input(
                    "metallic", tooltip="0 dielectric, 1 metal.", default=0.0, min=0.0, max=1.0, step=0.01
                ),
                io.Float.Input(
                    "bump",
                    default=0.0,
                    min=0.0,
                    max=2.0,
                    step=0.01,
                    tooltip="Tilt of the tangent-space normal; 0 = flat.",
                ),
            ],
            outputs=[TEXTURE.Output("texture", display_name="texture")],
        )

    @classmethod
    @finite_numbers
    def execute(
        cls, pattern: str, frequency: float, roughness: float, metallic: float, bump: float
    ) -> io.NodeOutput:
        return io.NodeOutput(ProceduralField(pattern, frequency, roughness, metallic, bump))
