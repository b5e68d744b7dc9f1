"""Built-in procedural environments and loading environment maps from image files.

Every map here is a lat-long image in the layout of :mod:`flashtex.light.latlong`: ``(H, 2H, 3)``
float32 linear HDR radiance, row 0 straight up (+Y), the image centre +X, u = 0.75 +Z (Blender's
and three.js's layout). Files in sRGB (PNG, JPEG) are converted to linear on load; float files
(HDR, EXR) are taken as linear.
"""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path

import numpy as np
import torch

from ..core.color import srgb_to_linear
from .latlong import latlong_solid_angle, latlong_to_dir
from .prefiltered import EnvironmentLight

# ----------------------------------------------------------------------------- procedural maps


def _blob(
    dirs: torch.Tensor, omega: torch.Tensor, axis: tuple[float, float, float], kappa: float
) -> torch.Tensor:
    """(H, W, 1) a von Mises-Fisher blob ``exp(kappa (d.axis - 1))`` (angular radius ~ 1 / sqrt(kappa))
    scaled so that its integral over the sphere is pi on this grid: its contribution to ``diffuse``
    for a normal facing it is then ~1 at any resolution."""
    a = dirs.new_tensor(axis)
    lobe = torch.exp(kappa * ((dirs * (a / a.norm())).sum(-1) - 1.0))
    return (lobe * (math.pi / (lobe * omega).sum()))[..., None]


def _procedural_grid(height: int) -> tuple[torch.Tensor, torch.Tensor]:
    if not isinstance(height, int) or isinstance(height, bool) or not 8 <= height <= 4096:
        raise ValueError(f"height must be an int in [8, 4096]. Got {height!r}")
    dirs = latlong_to_dir(height, 2 * height, dtype=torch.float64)
    return dirs, latlong_solid_angle(height, 2 * height, dtype=torch.float64)


def _rgb(r: float, g: float, b: float) -> torch.Tensor:
    return torch.tensor([r, g, b], dtype=torch.float64, device="cpu")


def studio_environment(height: int = 256) -> torch.Tensor:
    """A neutral photo studio: a dim grey gradient with soft key, fill and rim lights.

    The key light (angular radius ~9 degrees) is in front of the object, upper right (towards +X,
    +Y, +Z); the fill is a broad glow low on the front left, the rim a light high behind. The lights
    keep their energy at any resolution. A white Lambert sphere seen by the front camera renders
    0.07 (lower left) to 0.9 (upper right), 0.58 on average.

    Args:
        height: H in [8, 4096]; the map is (H, 2H, 3).

    Returns:
        (H, 2H, 3) float32 linear HDR.

    Example:
        >>> studio_environment(16).shape
        torch.Size([16, 32, 3])
    """
    dirs, omega = _procedural_grid(height)
    image = (0.10 + 0.06 * dirs[..., 1:2]) * _rgb(1.0, 1.0, 1.0)
    image = image + 0.78 * _blob(dirs, omega, (0.55, 0.6, 0.8), 40.0) * _rgb(1.0, 0.97, 0.92)  # key
    image = image + 0.24 * _blob(dirs, omega, (-0.8, 0.05, 0.6), 12.0) * _rgb(0.92, 0.96, 1.0)  # fill
    image = image + 0.45 * _blob(dirs, omega, (-0.3, 0.55, -0.8), 60.0) * _rgb(1.0, 1.0, 1.0)  # rim
    return image.to(torch.float32)


@functools.lru_cache(maxsize=1)
def default_light() -> EnvironmentLight:
    """The light used when none is given: :func:`studio_environment` at its default size,
    prefiltered once per process and shared (on the CPU; ``.to(device)`` returns a moved copy).

    The same object comes back on every call, so treat it as read-only: :class:`EnvironmentLight`'s
    ``rotated``, ``scaled`` and ``to`` return new lights and never change this one.

    Example:
        >>> default_light() is default_light()
        True
    """
    # Cached across calls: made outside inference mode, or a later autograd use would fail
    # (ComfyUI runs every node under torch.inference_mode()).
    with torch.inference_mode(False):
        return EnvironmentLight(studio_environment())


def outdoor_environment(height: int = 256) -> torch.Tensor:
    """A clear day: blue sky gradient, a sun disc with a soft halo, brownish ground.

    The sun stands 55 degrees high, front right (direction (1, 2, 1) / sqrt(6)). Its disc (radius
    2 degrees, edge softened to at least a texel) and halo keep their energy at any resolution. A
    white Lambert sphere seen by the front camera renders 0.05 (lower left, lit by the ground) to
    0.89 (upper right), 0.41 on average.

    Args:
        height: H in [8, 4096]; the map is (H, 2H, 3).

    Returns:
        (H, 2H, 3) float32 linear HDR.
    """
    dirs, omega = _procedural_grid(height)
    y = dirs[..., 1:2]
    horizon, zenith = _rgb(0.62, 0.72, 0.85), _rgb(0.16, 0.30, 0.70)
    sky = 0.62 * (horizon + (zenith - horizon) * y.clamp(min=0.0).sqrt())
    ground = 0.16 * _rgb(0.55, 0.42, 0.30) * (1.0 + 0.6 * y.clamp(max=0.0))
    image = ground + (sky - ground) * torch.sigmoid(y / 0.01)  # a ~1 degree soft horizon

    sun = (1.0, 2.0, 1.0)
    angle = torch.acos((dirs * (_rgb(*sun) / math.sqrt(6.0))).sum(-1).clamp(-1.0, 1.0))
    radius, edge = math.radians(2.0), max(math.radians(0.5), math.pi / height)
    disc = ((radius + 0.5 * edge - angle) / edge).clamp(0.0, 1.0)
    disc = disc * disc * (3.0 - 2.0 * disc)  # smoothstep edge
    disc = (disc * (math.pi / (disc * omega).sum()))[..., None]
    warm = _rgb(1.0, 0.95, 0.85)
    image = image + (0.58 * disc + 0.08 * _blob(dirs, omega, sun, 300.0)) * warm
    return image.to(torch.float32)


# ----------------------------------------------------------------------------- files


def load_environment(path: str | os.PathLike) -> torch.Tensor:
    """Read a lat-long environment map with OpenImageIO.

    Float images (.hdr, .exr, float TIFF) are taken as linear; integer images (.png, .jpg) as
    sRGB and converted to linear. One or two channels become grey; channels past RGB are dropped.
    Negative values (some EXR filters leave tiny ones) are clamped to 0.

    Args:
        path: the image file.

    Returns:
        (H, W, 3) float32 linear, W = 2 H, on the CPU.

    Raises:
        ValueError: no such file, a file OpenImageIO cannot read, an aspect other than 2:1, or
            NaN/infinite pixels.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"environment map {p.name!r} does not exist or is not a file")
    inp = _open_image(p)
    try:
        spec = inp.spec()
        pixels = inp.read_image(_oiio().FLOAT)
        integer = spec.format.basetype not in (_oiio().HALF, _oiio().FLOAT, _oiio().DOUBLE)
    finally:
        inp.close()
    if pixels is None:
        raise ValueError(f"cannot read environment map {p.name!r}: {_oiio().geterror() or 'read failed'}")
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    if spec.width != 2 * spec.height:
        raise ValueError(
            f"environment map {p.name!r} must be a lat-long (equirectangular) image with width = 2 x "
            f"height. Got {spec.width} x {spec.height} (width x height)"
        )
    rgb = pixels[..., :3] if spec.nchannels >= 3 else np.repeat(pixels[..., :1], 3, axis=-1)
    bad = int((~np.isfinite(rgb)).any(axis=-1).sum())
    if bad:
        raise ValueError(
            f"environment map {p.name!r} has {bad} pixels with NaN or infinite values; fix them in an "
            "image editor (e.g. clamp or inpaint them) and save it again"
        )
    if integer:
        rgb = srgb_to_linear(rgb)
    return torch.from_numpy(np.ascontiguousarray(np.maximum(rgb, 0.0), dtype=np.float32))


def _oiio():
    import OpenImageIO as oiio  # imported on first use: most of the module does not need it

    return oiio


def _open_image(p: Path):
    oiio = _oiio()
    inp = oiio.ImageInput.open(str(p))
    if inp is None:
        raise ValueError(f"cannot read environment map {p.name!r}: {oiio.geterror() or 'unknown format'}")
    return inp
