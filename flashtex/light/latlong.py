"""The lat-long (equirectangular) map: directions <-> texels, solid angles, wrapped lookups.

Conventions:

* World: right-handed, +Y up (glTF). The front camera sits on +Z and looks down -Z.
* Lat-long image: ``(H, W, 3)`` float32 linear HDR with ``W = 2 H``. Row 0 is straight up (+Y),
  the last row straight down (-Y). For a unit direction ``d``::

      u = 0.5 + atan2(d.z, d.x) / (2 pi),   v = acos(d.y) / pi,   column = u W,   row = v H

  with texel centres at ``(column, row) + 0.5``. The image centre ``(u, v) = (0.5, 0.5)`` is
  +X, ``u = 0.75`` is +Z (the front camera's side), ``u = 0.25`` is -Z (what the front camera
  sees behind the object), and the left/right edges are -X. Lookups are bilinear, wrapping in u
  and clamped in v.
* This is Blender's and three.js's layout, so an HDRI lights the same side of an object in
  either of them and here. three.js's ``equirectUv(dir)`` is ``(atan(d.z, d.x) / 2 pi + 0.5,
  asin(d.y) / pi + 0.5)`` with v from the bottom row; Blender's world ``Environment Texture``
  (Equirectangular) has +X (Blender's and glTF's) at the centre and Blender's -Y, glTF's +Z, at
  u = 0.75.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from ..core.checks import check_shape, check_tensor


def latlong_to_dir(
    height: int, width: int, device: torch.device | str | None = None, dtype: torch.dtype = torch.float32
) -> torch.Tensor:
    """Unit directions through the texel centres of a lat-long image.

    Args:
        height, width: image size (any; environment maps have ``width = 2 height``).
        device, dtype: of the result (None: the CPU).

    Returns:
        (H, W, 3) unit world directions; ``[0, 0]`` is near +Y, ``[H // 2, W // 2]`` near +X.

    Example:
        >>> latlong_to_dir(2, 4)[1, 2]  # row just below the horizon, u = 0.625
        tensor([ 0.5000, -0.7071,  0.5000])
    """
    if height < 1 or width < 1:
        raise ValueError(f"height and width must be >= 1. Got {height} x {width}")
    device = "cpu" if device is None else device
    v = (torch.arange(height, device=device, dtype=torch.float64) + 0.5) / height
    u = (torch.arange(width, device=device, dtype=torch.float64) + 0.5) / width
    uv = torch.stack(torch.broadcast_tensors(u[None, :], v[:, None]), dim=-1)
    return latlong_uv_to_dir(uv).to(dtype)


def latlong_uv_to_dir(uv: torch.Tensor) -> torch.Tensor:
    """Unit directions of lat-long coordinates ``(u, v)`` (..., 2) -> (..., 3), the inverse of
    :func:`dir_to_latlong_uv`: ``theta = v pi`` from +Y, ``phi = (u - 0.5) 2 pi`` from +X towards +Z.

    Example:
        >>> latlong_uv_to_dir(torch.tensor([0.75, 0.5]))  # +Z
        tensor([-4.3711e-08, -4.3711e-08,  1.0000e+00])
    """
    check_tensor("uv", uv)
    check_shape("uv", uv, ("*", 2))
    theta = uv[..., 1] * math.pi
    phi = (uv[..., 0] - 0.5) * (2.0 * math.pi)
    # Inverse of u = 0.5 + atan2(z, x) / (2 pi), v = acos(y) / pi.
    sin_theta = torch.sin(theta)
    return torch.stack([sin_theta * torch.cos(phi), torch.cos(theta), sin_theta * torch.sin(phi)], dim=-1)


def dir_to_latlong_uv(dirs: torch.Tensor) -> torch.Tensor:
    """Lat-long coordinates of directions (inverse of :func:`latlong_to_dir`).

    Args:
        dirs: (..., 3) world directions; they need not be unit length. A zero vector maps to
            (0.5, 0); gradients stay finite everywhere, the poles included.

    Returns:
        (..., 2) ``(u, v)`` in [0, 1].

    Example:
        >>> dir_to_latlong_uv(torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]))
        tensor([[0.5000, 0.5000],
                [0.2500, 0.5000],
                [0.5000, 0.0000]])
    """
    check_tensor("dirs", dirs)
    check_shape("dirs", dirs, ("*", 3))
    a, b = _angles(*dirs.unbind(-1))
    return torch.stack([0.5 + a / (2.0 * math.pi), b / math.pi], dim=-1)


def latlong_solid_angle(
    height: int, width: int, device: torch.device | str | None = None, dtype: torch.dtype = torch.float32
) -> torch.Tensor:
    """(H, W) solid angle of each texel in steradians; the sum is exactly 4 pi.

    A texel between polar angles ``theta0`` and ``theta1`` spans ``2 pi / W (cos theta0 - cos theta1)``.

    Example:
        >>> round(float(latlong_solid_angle(8, 16).sum() / math.pi), 6)
        4.0
    """
    if height < 1 or width < 1:
        raise ValueError(f"height and width must be >= 1. Got {height} x {width}")
    device = "cpu" if device is None else device
    edges = torch.arange(height + 1, device=device, dtype=torch.float64) * (math.pi / height)
    band = torch.cos(edges[:-1]) - torch.cos(edges[1:])
    return (band[:, None] * (2.0 * math.pi / width)).expand(height, width).to(dtype).contiguous()


def _angles(x: torch.Tensor, y: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(atan2(z, x), atan2(sqrt(x^2 + z^2), y))``: azimuth in [-pi, pi], polar angle in [0, pi].

    atan2 has a NaN gradient at (0, 0) and sqrt an infinite one at 0, which straight-up normals
    (a floor) and zero vectors (background pixels) hit exactly; the guarded forms keep every
    gradient finite there (zero at the poles) and the values exact.
    """
    rho2 = x * x + z * z
    pole = rho2 < 1e-20
    azimuth = torch.atan2(torch.where(pole, 0.0, z), torch.where(pole, 1.0, x))
    rho = torch.where(pole, 0.0, torch.sqrt(torch.where(pole, 1.0, rho2)))
    polar = torch.atan2(rho, torch.where(pole & (y * y < 1e-20), 1.0, y))
    return azimuth, polar


def _wrapped_uv(
    x: torch.Tensor, y: torch.Tensor, z: torch.Tensor, u_shift: float = 0.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(2u - 1, 2v - 1)`` in [-1, 1] of direction components, u shifted by ``u_shift``, wrapped."""
    azimuth, polar = _angles(x, y, z)
    s = azimuth * (1.0 / math.pi)
    if u_shift != 0.0:
        s = torch.remainder(s + (2.0 * u_shift + 1.0), 2.0) - 1.0
    return s, polar * (2.0 / math.pi) - 1.0


def _pad_wrap(image: torch.Tensor) -> torch.Tensor:
    """(C, H, W) -> (C, H, W + 2): a column from the other side on each edge, so that bilinear
    lookups wrap in u (``padding_mode="border"`` clamps in v)."""
    return torch.cat([image[..., -1:], image, image[..., :1]], dim=-1).contiguous()


def _sample(texture: torch.Tensor, dirs: torch.Tensor, u_shift: float = 0.0) -> torch.Tensor:
    """Bilinear lookup in a padded lat-long texture (C, H, W + 2): dirs (P, 3) -> (P, C)."""
    width = texture.shape[-1] - 2
    s, gy = _wrapped_uv(*dirs.unbind(-1), u_shift=u_shift)
    # The padded column p = u W + 0.5 sits at (2 p + 1) / (W + 2) - 1 = (2u - 1) W / (W + 2).
    grid = torch.stack([s * (width / (width + 2.0)), gy], dim=-1).reshape(1, 1, -1, 2)
    out = F.grid_sample(
        texture.to(dirs.dtype)[None], grid, mode="bilinear", padding_mode="border", align_corners=False
    )
    return out[0, :, 0].transpose(0, 1)
