"""Relight previews: a textured mesh under a rotating light and/or from an orbiting camera."""

from __future__ import annotations

import torch

from ..core.checks import check_choice
from ..core.color import linear_to_display
from ..texture.field import field_on
from .cameras import orbit_cameras
from .gbuffer import RenderMesh, material_from_field, material_from_maps, shade_surface, surface
from .visibility import downsample

ORBITS = ("light", "camera", "both")


def render_turntable(
    mesh: RenderMesh,
    light,
    field=None,
    maps=None,
    frames: int = 24,
    orbit: str = "light",
    elevation_deg: float = 15.0,
    azimuth_deg: float = 0.0,
    distance: float = 5.0,
    fov_deg: float = 30.0,
    size: int = 512,
    supersample: int = 2,
    exposure: float = 1.0,
    backend: str = "auto",
    on_frame=None,
) -> torch.Tensor:
    """Render ``frames`` views as a full turn of the light, the camera, or both (opposite ways).

    Args:
        mesh: the mesh; with ``maps`` it needs the UVs the maps were baked on. Frames are
            rendered on its device (a field module is copied there); ``light`` must be there too.
        light: an environment light with ``rotated(deg)`` (:mod:`flashtex.light.prefiltered`).
        field: a material field, or ``maps``: baked :class:`~flashtex.texture.bake.TextureMaps` (one of them).
        orbit: ``"light"`` turns the environment (the object and camera stay: lighting is not baked
            in if highlights move over a still texture), ``"camera"`` orbits the camera, ``"both"``.
        size: square frame size in pixels; supersample: AA factor.

    Returns:
        (frames, size, size, 3) float32 display sRGB in [0, 1], ready for SaveAnimatedWEBP.
    """
    check_choice("orbit", orbit, ORBITS)
    if (field is None) == (maps is None):
        raise ValueError("give exactly one of field (a texture) or maps (a baked result)")
    if frames < 1:
        raise ValueError(f"frames must be >= 1. Got {frames}")
    if field is not None:
        field = field_on(field, mesh.device)
    out = []
    steps = torch.arange(frames, dtype=torch.float32, device="cpu") * (360.0 / frames)
    static_surf = None
    for k, step in enumerate(steps.tolist()):
        cam_az = azimuth_deg + (step if orbit in ("camera", "both") else 0.0)
        light_rot = -step if orbit == "both" else (step if orbit == "light" else 0.0)
        if static_surf is None or orbit != "light":
            cams = orbit_cameras([cam_az], [elevation_deg], distance, fov_deg)
            surf = surface(mesh, cams, size * supersample, size * supersample, backend)
            material = (
                material_from_field(field, surf) if field is not None else material_from_maps(maps, surf)
            )
            static_surf = (surf, material)
        surf, material = static_surf
        rgb = shade_surface(surf, material, light.rotated(light_rot))
        if supersample > 1:
            rgb = downsample(rgb, supersample)
        out.append(linear_to_display(rgb, exposure)[0])
        if on_frame is not None:
            on_frame(k + 1, frames)
    return torch.stack(out)
