"""FlashTex Views: orbit cameras (the canonical FlashTex views by default) -> FLASHTEX_VIEWS."""

from __future__ import annotations

import math

from comfy_api.latest import io

from ..flashtex.render.cameras import orbit_cameras
from ._common import CATEGORY, VIEWS, node_errors
from ._inputs import finite_numbers

NAME = "FlashTex Views"


def _angles(text: str, what: str, limit: float) -> list[float]:
    try:
        values = [float(x) for x in text.replace(";", ",").split(",") if x.strip()]
    except ValueError as exc:
        raise ValueError(
            f"{what} must be numbers separated by commas, e.g. '0, 180, -75, 75'. Got {text!r}"
        ) from exc
    bad = [v for v in values if not (math.isfinite(v) and -limit <= v <= limit)]
    if bad:
        raise ValueError(f"{what} must be finite numbers in [{-limit:g}, {limit:g}] degrees. Got {bad[0]}")
    return values


class Views(io.ComfyNode):
    @classmethod
    def define_schema(cls) -> io.Schema:
        return io.Schema(
            node_id="FlashTexViews",
            display_name=NAME,
            category=CATEGORY,
            description="Cameras on a sphere looking at the mesh. Azimuth 0 = front (+Z), 90 = right (+X); "
            "elevation > 0 looks from above. Defaults are FlashTex's four reference views.",
            inputs=[
                io.String.Input(
                    "azimuths_deg",
                    tooltip="Comma-separated camera azimuths in degrees: 0 = front (+Z), 90 = right (+X).",
                    default="0, 180, -75, 75",
                ),
                io.String.Input(
                    "elevations_deg",
                    tooltip="Comma-separated elevations in degrees, one per azimuth; > 0 looks from above.",
                    default="0, 0, 15, 15",
                ),
                io.Float.Input(
                    "distance",
                    default=5.0,
                    min=1.5,
                    max=100.0,
                    step=0.1,
                    tooltip="From the centre; the mesh fits in a box of half-size 1.",
                ),
                io.Float.Input(
                    "fov_deg",
                    tooltip="Vertical field of view of every camera, degrees (FlashTex: 30).",
                    default=30.0,
                    min=1.0,
                    max=120.0,
                    step=0.5,
                ),
            ],
            outputs=[VIEWS.Output("views", display_name="views")],
        )

    @classmethod
    @finite_numbers
    def execute(
        cls, azimuths_deg: str, elevations_deg: str, distance: float, fov_deg: float
    ) -> io.NodeOutput:
        with node_errors(NAME):
            az, el = _angles(azimuths_deg, "azimuths_deg", 360), _angles(elevations_deg, "elevations_deg", 90)
            if not az:
                raise ValueError("give at least one azimuth")
            if len(el) == 1:
                el = el * len(az)
            return io.NodeOutput(orbit_cameras(az, el, distance, fov_deg))
