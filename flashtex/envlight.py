"""Environment light for split-sum image-based lighting, in plain torch (CPU or CUDA).

The light is a lat-long (equirectangular) HDR image, prefiltered once at construction into

* an irradiance map for diffuse shading (cosine convolution), and
* :data:`SPECULAR_LEVELS` GGX-prefiltered maps at roughness levels from :data:`MIN_ROUGHNESS` to 1,
  the first factor of the split-sum specular term (Karis 2013, with n = v = r),

plus a fixed 2D table (:func:`fg_table`) over ``(n.v, roughness)`` for the second factor. The
shading model that combines them is :func:`flashtex.shading.shade`; the GGX terms it uses (D, G,
F) are defined here once, so that the prefilter, the table and the BRDF cannot disagree.

Both prefilters are exact discrete convolutions over every texel of a downsampled copy of the map,
not sampled: a kernel of the angle between two directions couples two rows of a lat-long map by
a circular convolution along u, so real FFTs along u make the whole sphere cheap (about 0.2 s for
a 512 x 256 map on two CPU cores), noise-free, and any lobe width (GGX tails included) costs the
same.

Conventions:

* World: right-handed, +Y up (glTF). The front camera sits on +Z and looks down -Z.
* Lat-long image: ``(H, W, 3)`` float32 linear HDR with ``W = 2 H``. Row 0 is straight up (+Y),
  the last row straight down (-Y). For a unit direction ``d``::

      u = 0.5 + atan2(d.x, -d.z) / (2 pi),   v = acos(d.y) / pi,   column = u W,   row = v H

  with texel centres at ``(column, row) + 0.5``. The image centre ``(u, v) = (0.5, 0.5)`` is
  -Z (what the front camera sees behind the object), ``u = 0.75`` is +X, ``u = 0.25`` is -X,
  and the left/right edges are +Z. Lookups are bilinear, wrapping in u and clamped in v.
* Rotation: ``rotation_deg`` turns the environment about +Y, counter-clockwise seen from above,
  as :func:`flashtex.cameras.rotation_y`: the rotated light seen in direction ``d`` is the
  unrotated map at ``rotation_y(-rotation_deg) @ d``. Rotating the light by +a therefore looks
  the same as rotating the object by -a. Rotation is a shift in u: nothing is re-prefiltered.
"""

from __future__ import annotations

import copy
import functools
import math
import numbers
import os
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ._checks import check_finite, check_range
from .color import srgb_to_linear

MIN_ROUGHNESS = 0.08
"""Perceptual roughness below which lookups are clamped (alpha = 0.0064): the sharpest prefiltered
level. Mirror-like surfaces below it would need the raw map at full resolution."""
MAX_ROUGHNESS = 1.0

SPECULAR_LEVELS = 12
_KNOT_POWER = 1.5
# Roughness of the prefiltered levels, r_i = r_0 + (1 - r_0) (i / (L - 1))^1.5: denser at low
# roughness, where the lobe (width ~ alpha = r^2) changes fastest relative to itself. Lookups are
# linear in roughness between neighbouring levels; that interpolation costs < 1% on average.
SPECULAR_ROUGHNESS = tuple(
    MIN_ROUGHNESS + (MAX_ROUGHNESS - MIN_ROUGHNESS) * (i / (SPECULAR_LEVELS - 1)) ** _KNOT_POWER
    for i in range(SPECULAR_LEVELS)
)
_FG_SAMPLES = 1024
SPECULAR_HEIGHT = 128  # rows of the stored specular levels (texel 1.4 degrees)
IRRADIANCE_HEIGHT = 64  # rows of the irradiance map (and of the copy it is convolved from)


# ----------------------------------------------------------------------------- lat-long mapping


def latlong_to_dir(
    height: int, width: int, device: torch.device | str | None = None, dtype: torch.dtype = torch.float32
) -> torch.Tensor:
    """Unit directions through the texel centres of a lat-long image.

    Args:
        height, width: image size (any; environment maps have ``width = 2 height``).
        device, dtype: of the result (None: the CPU).

    Returns:
        (H, W, 3) unit world directions; ``[0, 0]`` is near +Y, ``[H // 2, W // 2]`` near -Z.

    Example:
        >>> latlong_to_dir(2, 4)[1, 2]  # row just below the horizon, u = 0.625
        tensor([ 0.5000, -0.7071, -0.5000])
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
    :func:`dir_to_latlong_uv`: ``theta = v pi`` from +Y, ``phi = (u - 0.5) 2 pi`` from -Z towards +X.

    Example:
        >>> latlong_uv_to_dir(torch.tensor([0.75, 0.5]))  # +X
        tensor([ 1.0000e+00, -4.3711e-08,  4.3711e-08])
    """
    _check_last_dim("uv", uv, 2)
    theta = uv[..., 1] * math.pi
    phi = (uv[..., 0] - 0.5) * (2.0 * math.pi)
    # Inverse of u = 0.5 + atan2(x, -z) / (2 pi), v = acos(y) / pi.
    sin_theta = torch.sin(theta)
    return torch.stack([sin_theta * torch.sin(phi), torch.cos(theta), -sin_theta * torch.cos(phi)], dim=-1)


def dir_to_latlong_uv(dirs: torch.Tensor) -> torch.Tensor:
    """Lat-long coordinates of directions (inverse of :func:`latlong_to_dir`).

    Args:
        dirs: (..., 3) world directions; they need not be unit length. A zero vector maps to
            (0.5, 0); gradients stay finite everywhere, the poles included.

    Returns:
        (..., 2) ``(u, v)`` in [0, 1].

    Example:
        >>> dir_to_latlong_uv(torch.tensor([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]))
        tensor([[0.5000, 0.5000],
                [0.5000, 0.0000]])
    """
    _check_last_dim("dirs", dirs, 3)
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
    """``(atan2(x, -z), atan2(sqrt(x^2 + z^2), y))``: azimuth in [-pi, pi], polar angle in [0, pi].

    atan2 has a NaN gradient at (0, 0) and sqrt an infinite one at 0, which straight-up normals
    (a floor) and zero vectors (background pixels) hit exactly; the guarded forms keep every
    gradient finite there (zero at the poles) and the values exact.
    """
    rho2 = x * x + z * z
    pole = rho2 < 1e-20
    azimuth = torch.atan2(torch.where(pole, 0.0, x), torch.where(pole, 1.0, -z))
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


# ----------------------------------------------------------------------------- GGX microfacet terms
# One definition for the prefilter, the FG table and flashtex.shading.brdf_ggx.


def ggx_alpha(roughness: torch.Tensor) -> torch.Tensor:
    """GGX alpha of a perceptual roughness: ``alpha = roughness^2``."""
    return roughness * roughness


def ggx_d(n_dot_h: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """GGX / Trowbridge-Reitz distribution ``alpha^2 / (pi ((n.h)^2 (alpha^2 - 1) + 1)^2)``."""
    a2 = alpha * alpha
    return a2 / (math.pi * (n_dot_h * n_dot_h * (a2 - 1.0) + 1.0) ** 2)


def smith_lambda(cos: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Smith's Lambda of GGX for a direction at ``cos`` > 0 to the normal:
    ``(sqrt(1 + alpha^2 (1 - cos^2) / cos^2) - 1) / 2``."""
    c2 = cos * cos
    return 0.5 * (torch.sqrt(1.0 + (alpha * alpha) * (1.0 - c2) / c2) - 1.0)


def smith_g(n_dot_v: torch.Tensor, n_dot_l: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """Height-correlated Smith masking-shadowing of GGX (Heitz 2014), cosines > 0:
    ``1 / (1 + Lambda(n.v) + Lambda(n.l))``."""
    return 1.0 / (1.0 + smith_lambda(n_dot_v, alpha) + smith_lambda(n_dot_l, alpha))


def fresnel_weight(v_dot_h: torch.Tensor) -> torch.Tensor:
    """Schlick's ``(1 - v.h)^5``, so that ``F = F0 + (1 - F0) fresnel_weight``."""
    return (1.0 - v_dot_h) ** 5


def fresnel_schlick(f0: torch.Tensor, v_dot_h: torch.Tensor) -> torch.Tensor:
    """Schlick Fresnel ``F0 + (1 - F0) (1 - v.h)^5``."""
    return f0 + (1.0 - f0) * fresnel_weight(v_dot_h)


def ggx_sample_visible(v: torch.Tensor, xi: torch.Tensor, alpha: torch.Tensor | float) -> torch.Tensor:
    """GGX half vectors distributed as the normals visible from ``v`` (Heitz 2018, "Sampling the
    GGX distribution of visible normals"): pdf ``G1(v) max(v.h, 0) D(h) / (n.v)``.

    For ``l = reflect(-v, h)`` the estimator of the specular integral is then just
    ``F G(v, l) / G1(v)`` (<= F): no large weights at grazing angles.

    Args:
        v: (..., 3) unit view directions in the local frame (+z = normal), z > 0.
        xi: (..., 2) uniform numbers in [0, 1).
        alpha: GGX alpha, a float or a tensor broadcasting against ``xi[..., 0]``.

    Returns:
        (..., 3) unit half vectors (broadcast shape), z >= 0.
    """
    alpha = torch.as_tensor(alpha, dtype=v.dtype, device=v.device)
    vh = torch.stack([alpha * v[..., 0], alpha * v[..., 1], v[..., 2].expand_as(alpha * v[..., 0])], dim=-1)
    vh = vh / vh.norm(dim=-1, keepdim=True)
    len2 = vh[..., 0] ** 2 + vh[..., 1] ** 2
    inv = torch.rsqrt(len2.clamp(min=1e-30))
    upright = len2 > 1e-30
    t1 = torch.stack(
        [
            torch.where(upright, -vh[..., 1] * inv, 1.0),
            torch.where(upright, vh[..., 0] * inv, 0.0),
            torch.zeros_like(len2),
        ],
        dim=-1,
    )
    t2 = torch.linalg.cross(vh, t1, dim=-1)
    r = torch.sqrt(xi[..., 0])
    phi = 2.0 * math.pi * xi[..., 1]
    p1, p2 = r * torch.cos(phi), r * torch.sin(phi)
    s = 0.5 * (1.0 + vh[..., 2])
    p2 = (1.0 - s) * torch.sqrt((1.0 - p1 * p1).clamp(min=0.0)) + s * p2
    p3 = torch.sqrt((1.0 - p1 * p1 - p2 * p2).clamp(min=0.0))
    nh = p1[..., None] * t1 + p2[..., None] * t2 + p3[..., None] * vh
    ne = torch.stack([alpha * nh[..., 0], alpha * nh[..., 1], nh[..., 2].clamp(min=0.0)], dim=-1)
    return ne / ne.norm(dim=-1, keepdim=True).clamp(min=1e-30)


def orthonormal_frame(n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(t, b)`` completing unit ``n`` (..., 3) to a right-handed orthonormal frame ``(t, b, n)``
    (Duff et al. 2017, "Building an orthonormal basis, revisited")."""
    x, y, z = n.unbind(-1)
    sign = torch.where(z >= 0, 1.0, -1.0).to(n.dtype)
    a = -1.0 / (sign + z)
    b = x * y * a
    t = torch.stack([1.0 + sign * x * x * a, sign * b, -sign * x], dim=-1)
    bt = torch.stack([b, sign + y * y * a, -y], dim=-1)
    return t, bt


def hammersley(
    n: int, dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu"
) -> torch.Tensor:
    """(n, 2) Hammersley points in [0, 1)^2: ``((i + 0.5) / n, radical inverse of i in base 2)``."""
    i = torch.arange(n, dtype=torch.int64, device=device)
    bits, rev = i.clone(), torch.zeros_like(i)
    for _ in range(32):
        rev = (rev << 1) | (bits & 1)
        bits = bits >> 1
    return torch.stack([(i.to(dtype) + 0.5) / n, rev.to(dtype) / 2.0**32], dim=-1)


# ----------------------------------------------------------------------------- prefiltering


def _downsample(image: torch.Tensor, height: int) -> torch.Tensor:
    """(C, H, W) lat-long -> (C, height, 2 height), texels averaged weighted by solid angle."""
    if image.shape[-2] == height:
        return image
    weight = latlong_solid_angle(image.shape[-2], image.shape[-1], image.device, image.dtype)
    num = F.adaptive_avg_pool2d((image * weight)[None], (height, 2 * height))[0]
    den = F.adaptive_avg_pool2d(weight[None, None], (height, 2 * height))[0]
    return num / den


def _cosines(height: int, width: int, device: torch.device) -> torch.Tensor:
    """(H, H, W) float32 ``cos`` of the angle between the centre of texel (row i, column 0) and
    texel (row k, column m) of a lat-long grid: ``cos ti cos tk + sin ti sin tk cos(2 pi m / W)``."""
    theta = (torch.arange(height, device=device, dtype=torch.float64) + 0.5) * (math.pi / height)
    ct, st = torch.cos(theta), torch.sin(theta)
    cd = torch.cos(torch.arange(width, device=device, dtype=torch.float64) * (2.0 * math.pi / width))
    cc = (ct[:, None] * ct[None, :]).float()[..., None]
    ss = (st[:, None] * st[None, :]).float()[..., None]
    return cc + ss * cd.float()


def _convolve(source: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Normalised spherical convolution of a lat-long map with a rotation-invariant kernel.

    ``out(o) = sum_s k(o.s) L(s) omega_s / sum_s k(o.s) omega_s`` over every source texel, exactly
    (no sampling noise). A kernel of ``o.s`` depends on the column only through the difference of
    azimuths, so each pair of rows is a circular convolution along u, done with real FFTs: the cost
    is H^2 W for the kernel plus H^2 (W / 2) C for the products, for any lobe width.

    Args:
        source: (C, H, W) float32.
        weights: (H, H, W) ``k(cos)`` of :func:`_cosines` for this grid (>= 0); overwritten.

    Returns:
        (C, H, W) float32, >= 0.
    """
    _, height, width = source.shape
    omega = latlong_solid_angle(height, width, source.device, source.dtype)[:, 0]
    k = weights.mul_(omega[None, :, None])  # in place: these are the largest tensors here
    norm = k.sum(dim=(1, 2))
    k_hat = torch.fft.rfft(k, dim=-1).permute(2, 0, 1)  # (F, i, k)
    l_hat = torch.fft.rfft(source, dim=-1).permute(2, 1, 0)  # (F, k, C)
    out = torch.fft.irfft(torch.bmm(k_hat, l_hat).permute(2, 1, 0), n=width, dim=-1)
    return (out / norm[None, :, None]).clamp(min=0.0)  # clamp: FFT round-off around zero


def _ggx_weights(cosines: torch.Tensor, positive: torch.Tensor, alpha: float) -> torch.Tensor:
    """The split-sum prefilter kernel for n = v = r = o: the GGX pdf of l (D(h) / 4) times n.l,
    with ``(o.h)^2 = (1 + o.l) / 2`` for h = normalize(o + l); ``positive`` is ``cosines.clamp(0)``.
    """
    a2 = alpha * alpha
    q = cosines * (0.5 * (a2 - 1.0)) + (1.0 + 0.5 * (a2 - 1.0))  # (o.h)^2 (a^2 - 1) + 1
    return q.mul_(q).reciprocal_().mul_(positive).mul_(a2 / math.pi)


def _irradiance(image: torch.Tensor) -> torch.Tensor:
    """(C, H, W) -> (C, Hi, 2 Hi), Hi = min(IRRADIANCE_HEIGHT, H): the cosine-weighted mean over the
    hemisphere (irradiance / pi), by brute-force convolution of a downsampled copy."""
    source = _downsample(image, min(IRRADIANCE_HEIGHT, image.shape[-2]))
    cosines = _cosines(source.shape[-2], source.shape[-1], source.device)
    # Normalised by the discrete weight sum (~pi): a constant environment stays exactly constant.
    return _convolve(source, cosines.clamp(min=0.0))


def _specular_atlas(image: torch.Tensor) -> torch.Tensor:
    """(C, H, W) -> (C, L (Hs + 2), 2 Hs + 2): the prefiltered levels of SPECULAR_ROUGHNESS at one
    resolution (Hs = min(SPECULAR_HEIGHT, H)), each padded by a wrapped column on both sides and a
    repeated row above and below, stacked top to bottom for 2D bilinear lookups.

    Each level is convolved on a copy of the map downsampled to about 2.5 texels across its lobe's
    half-maximum width (~2.6 alpha radians), at least 64 rows, and upsampled (bilinear) to Hs rows.
    """
    hb = min(SPECULAR_HEIGHT, image.shape[-2])
    out_dirs = latlong_to_dir(hb, 2 * hb, image.device, image.dtype).reshape(-1, 3)
    sources: dict[int, tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}
    levels = []
    for roughness in SPECULAR_ROUGHNESS:
        alpha = roughness * roughness
        rows = min(hb, max(64, 2 ** math.ceil(math.log2(2.5 / alpha))))
        if rows not in sources:
            cosines = _cosines(rows, 2 * rows, image.device)
            sources[rows] = (_downsample(image, rows), cosines, cosines.clamp(min=0.0))
        src, cosines, positive = sources[rows]
        level = _convolve(src, _ggx_weights(cosines, positive, alpha))
        if rows != hb:
            level = _sample(_pad_wrap(level), out_dirs).T.reshape(-1, hb, 2 * hb)
        level = _pad_wrap(level)
        levels.append(torch.cat([level[:, :1], level, level[:, -1:]], dim=1))
    return torch.cat(levels, dim=1).contiguous()


def _level_index(roughness: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(lower, frac)``: the roughness (clamped) lies ``frac`` of the way from level ``lower`` to
    ``lower + 1`` of SPECULAR_ROUGHNESS, linearly in roughness. ``lower`` carries no gradient."""
    r = roughness.clamp(MIN_ROUGHNESS, MAX_ROUGHNESS)
    span, top = MAX_ROUGHNESS - MIN_ROUGHNESS, SPECULAR_LEVELS - 1
    with torch.no_grad():
        lower = torch.floor(((r - MIN_ROUGHNESS) / span) ** (1.0 / _KNOT_POWER) * top).clamp(0, top - 1)
        r0 = (lower / top) ** _KNOT_POWER * span + MIN_ROUGHNESS
        step = ((lower + 1) / top) ** _KNOT_POWER * span + MIN_ROUGHNESS - r0
    return lower, (r - r0) / step


# ----------------------------------------------------------------------------- the light


class EnvironmentLight:
    """A lat-long HDR environment prefiltered for split-sum shading.

    Construction prefilters on the device of ``latlong`` (~0.2 s for 512 x 256 on two CPU cores):
    the irradiance (cosine convolution of a copy at most 128 x 64, stored at that size) and
    :data:`SPECULAR_LEVELS` GGX levels, each convolved at 128 x 64 to 256 x 128 (about 2.5 texels
    across its lobe) and stored at up to 256 x 128. Lookups are bilinear, and linear in roughness
    between levels. :meth:`rotated`, :meth:`scaled` and :meth:`to` return lights that share (or
    move) the prefiltered data; the lookups expect their inputs on :attr:`device`.

    Args:
        latlong: (H, 2H, 3) float linear HDR radiance, H >= 2, finite and >= 0 (convention in the
            module docstring). Kept as float32.
        intensity: scale of every lookup, >= 0.
        rotation_deg: turn about +Y, counter-clockwise seen from above (module docstring).

    Raises:
        TypeError: ``latlong`` is not a floating-point tensor.
        ValueError: a wrong shape, NaN/inf or negative values, or a bad intensity or rotation.

    Example:
        >>> light = EnvironmentLight(torch.full((16, 32, 3), 0.5))
        >>> light.diffuse(torch.tensor([[0.0, 1.0, 0.0]]))
        tensor([[0.5000, 0.5000, 0.5000]])
    """

    def __init__(self, latlong: torch.Tensor, intensity: float = 1.0, rotation_deg: float = 0.0):
        if not isinstance(latlong, torch.Tensor) or not latlong.is_floating_point():
            got = latlong.dtype if isinstance(latlong, torch.Tensor) else type(latlong).__name__
            raise TypeError(f"latlong must be a floating-point torch.Tensor. Got {got}")
        if latlong.dim() != 3 or latlong.shape[2] != 3 or latlong.shape[1] != 2 * latlong.shape[0]:
            raise ValueError(
                f"latlong must have shape (H, 2H, 3): a 2:1 lat-long RGB image. Got {tuple(latlong.shape)}"
            )
        if latlong.shape[0] < 2:
            raise ValueError(f"latlong must have at least 2 rows. Got {latlong.shape[0]}")
        check_finite("latlong", latlong)
        if bool((latlong < 0).any()):
            raise ValueError("latlong holds negative radiance; clamp it to >= 0 (load_environment does)")
        _check_scalar("intensity", intensity, low=0.0)
        _check_scalar("rotation_deg", rotation_deg)
        with torch.no_grad():
            image = latlong.detach().to(torch.float32).permute(2, 0, 1).contiguous()
            self._radiance = _pad_wrap(image)
            self._irradiance = _pad_wrap(_irradiance(image))
            self._specular = _specular_atlas(image)
        self.intensity = float(intensity)
        self.rotation_deg = float(rotation_deg)

    @property
    def height(self) -> int:
        """H of the (H, 2H) map."""
        return int(self._radiance.shape[-2])

    @property
    def device(self) -> torch.device:
        return self._radiance.device

    @property
    def latlong(self) -> torch.Tensor:
        """(H, 2H, 3) float32 the map as given, without intensity and rotation (a view)."""
        return self._radiance[:, :, 1:-1].permute(1, 2, 0)

    def rotated(self, angle_deg: float) -> EnvironmentLight:
        """This light turned a further ``angle_deg`` about +Y: rotations add up."""
        _check_scalar("angle_deg", angle_deg)
        out = copy.copy(self)
        out.rotation_deg = self.rotation_deg + float(angle_deg)
        return out

    def scaled(self, factor: float) -> EnvironmentLight:
        """This light with its intensity multiplied by ``factor`` >= 0."""
        _check_scalar("factor", factor, low=0.0)
        out = copy.copy(self)
        out.intensity = self.intensity * float(factor)
        return out

    def to(self, device: torch.device | str) -> EnvironmentLight:
        """This light with its prefiltered data on ``device``."""
        out = copy.copy(self)
        out._radiance, out._irradiance, out._specular = (
            t.to(device) for t in (self._radiance, self._irradiance, self._specular)
        )
        return out

    @property
    def _u_shift(self) -> float:
        # rotation_y(-a) d has azimuth phi + a, so the lookup moves by a / 360 in u.
        return (self.rotation_deg / 360.0) % 1.0

    def radiance(self, dirs: torch.Tensor) -> torch.Tensor:
        """Radiance arriving from ``dirs`` (..., 3) world directions -> (..., 3) linear (bilinear)."""
        self._check_input("dirs", dirs)
        out = _sample(self._radiance, dirs.reshape(-1, 3), self._u_shift) * self.intensity
        return out.reshape(*dirs.shape[:-1], 3)

    def diffuse(self, normals: torch.Tensor) -> torch.Tensor:
        """Irradiance / pi for ``normals`` (..., 3) unit world -> (..., 3): the cosine-weighted mean
        radiance over the hemisphere, so a Lambert surface shades as ``albedo * diffuse(n)``."""
        self._check_input("normals", normals)
        out = _sample(self._irradiance, normals.reshape(-1, 3), self._u_shift) * self.intensity
        return out.reshape(*normals.shape[:-1], 3)

    def specular(self, dirs: torch.Tensor, roughness: torch.Tensor | float) -> torch.Tensor:
        """GGX-prefiltered radiance, the split-sum first factor (n = v = r).

        Args:
            dirs: (..., 3) unit world reflection directions.
            roughness: (..., 1) perceptual roughness broadcasting against ``dirs[..., :1]``, or a
                float; clamped to [MIN_ROUGHNESS, 1] (alpha = roughness^2).

        Returns:
            (..., 3) linear, of the broadcast shape; linear in roughness between the levels.
        """
        self._check_input("dirs", dirs)
        if not isinstance(roughness, torch.Tensor):
            roughness = torch.full((1,), float(roughness), dtype=dirs.dtype, device=dirs.device)
        _check_last_dim("roughness", roughness, 1)
        lead = torch.broadcast_shapes(dirs.shape[:-1], roughness.shape[:-1])
        d = dirs.expand(*lead, 3).reshape(-1, 3)
        lower, frac = _level_index(roughness.to(d.dtype).expand(*lead, 1).reshape(-1))
        atlas = self._specular.to(d.dtype)
        rows, wb = atlas.shape[-2], atlas.shape[-1] - 2
        hb = rows // SPECULAR_LEVELS - 2
        s, gv = _wrapped_uv(*d.unbind(-1), u_shift=self._u_shift)
        gx = s * (wb / (wb + 2.0))
        # Atlas row of (v, level k): k (hb + 2) + 1 + (v hb - 0.5); normalised (2 row + 1) / rows - 1.
        gy = (2.0 * (lower * (hb + 2.0)) + (gv + 1.0) * hb + 2.0) / rows - 1.0
        grid = torch.stack([torch.stack([gx, gy], -1), torch.stack([gx, gy + 2.0 * (hb + 2.0) / rows], -1)])
        out = F.grid_sample(
            atlas[None], grid[None], mode="bilinear", padding_mode="border", align_corners=False
        )
        lo, hi = out[0, :, 0], out[0, :, 1]
        return ((lo + (hi - lo) * frac) * self.intensity).transpose(0, 1).reshape(*lead, 3)

    def _check_input(self, name: str, x: torch.Tensor) -> None:
        _check_last_dim(name, x, 3)
        if x.device != self.device:
            raise ValueError(
                f"{name} is on {x.device} but the light is on {self.device}; use light.to(device)"
            )

    def __repr__(self) -> str:
        return (
            f"EnvironmentLight({2 * self.height}x{self.height}, intensity={self.intensity:g}, "
            f"rotation_deg={self.rotation_deg:g}, device={self.device})"
        )


# ----------------------------------------------------------------------------- FG table


def fg_table(size: int = 32) -> torch.Tensor:
    """The split-sum second factor for the GGX BRDF of :mod:`flashtex.shading`.

    For Schlick Fresnel ``F = F0 + (1 - F0)(1 - v.h)^5`` the hemispherical integral of the specular
    BRDF times n.l is ``F0 A + B``, with ``A = int f/F (1 - (1 - v.h)^5) n.l`` and
    ``B = int f/F (1 - v.h)^5 n.l``. Integrated once (cached) with the same D, G and F as
    :func:`flashtex.shading.brdf_ggx` (:func:`ggx_d`, :func:`smith_g`, :func:`fresnel_schlick`),
    by sampling visible normals (:func:`ggx_sample_visible`) at 1024 Hammersley points per cell in
    float64; A + B, the directional albedo at F0 = 1, is <= 1 by construction.

    Args:
        size: cells per axis, in [2, 256].

    Returns:
        (size, size, 2) float32 ``(A, B)``; cell ``[i, j]`` is at ``n.v = i / (size - 1)`` and
        ``roughness = j / (size - 1)`` (corner-aligned; n.v >= 1e-3 and roughness >= 0.02 are used
        at the first row and column). Shared and cached: do not modify it in place.

    Example:
        >>> fg_table(8).shape
        torch.Size([8, 8, 2])
    """
    if isinstance(size, bool) or not isinstance(size, int):
        raise ValueError(f"size must be an int. Got {size!r}")
    check_range("size", size, 2, 256)
    # Cached across calls: made outside inference mode, or a later autograd use would fail
    # (ComfyUI runs every node under torch.inference_mode()).
    with torch.inference_mode(False):
        return _fg_table(size)


@functools.lru_cache(maxsize=4)
def _fg_table(size: int) -> torch.Tensor:
    grid = torch.linspace(0.0, 1.0, size, dtype=torch.float64, device="cpu")
    n_dot_v = grid.clamp(min=1e-3)[:, None, None]  # (size, 1, 1)
    alpha = ggx_alpha(grid.clamp(min=0.02))[None, :, None]  # (1, size, 1)
    v = torch.stack([torch.sqrt(1.0 - n_dot_v**2), torch.zeros_like(n_dot_v), n_dot_v], dim=-1)
    h = ggx_sample_visible(v, hammersley(_FG_SAMPLES)[None, None], alpha)  # (size, size, N, 3)
    v_dot_h = (v * h).sum(-1)
    n_dot_l = 2.0 * v_dot_h * h[..., 2] - n_dot_v
    # Visible-normal sampling: each sample weighs G(v, l) / G1(v) (times F).
    lam_v = smith_lambda(n_dot_v, alpha)
    w = (1.0 + lam_v) / (1.0 + lam_v + smith_lambda(n_dot_l.clamp(min=1e-12), alpha))
    w = torch.where(n_dot_l > 0, w, 0.0)
    fc = fresnel_weight(v_dot_h.clamp(0.0, 1.0))
    return torch.stack([(w * (1.0 - fc)).mean(-1), (w * fc).mean(-1)], dim=-1).to(torch.float32)


@functools.lru_cache(maxsize=8)
def _fg_texture(size: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    with torch.inference_mode(False):  # cached: must stay an ordinary tensor (see fg_table)
        return fg_table(size).permute(2, 0, 1)[None].to(device=device, dtype=dtype).contiguous()


def fg_lookup(
    n_dot_v: torch.Tensor, roughness: torch.Tensor, size: int = 32
) -> tuple[torch.Tensor, torch.Tensor]:
    """Bilinear lookup of :func:`fg_table` (differentiable in both arguments).

    Args:
        n_dot_v: (..., 1) cosine between normal and view direction, clamped to [0, 1].
        roughness: (..., 1) perceptual roughness, broadcasting against ``n_dot_v``; clamped to [0, 1].

    Returns:
        ``(A, B)``, each (..., 1) of the broadcast shape: the specular integral is ``F0 A + B``.
    """
    _check_last_dim("n_dot_v", n_dot_v, 1)
    _check_last_dim("roughness", roughness, 1)
    lead = torch.broadcast_shapes(n_dot_v.shape[:-1], roughness.shape[:-1])
    nv = n_dot_v.expand(*lead, 1).reshape(-1)
    r = roughness.to(nv.dtype).expand(*lead, 1).reshape(-1)
    # x indexes the last axis (roughness), y the first (n.v); corner-aligned cells.
    grid = torch.stack([r.clamp(0.0, 1.0) * 2.0 - 1.0, nv.clamp(0.0, 1.0) * 2.0 - 1.0], dim=-1)
    tex = _fg_texture(size, nv.device, nv.dtype)
    out = F.grid_sample(
        tex, grid.reshape(1, 1, -1, 2), mode="bilinear", padding_mode="border", align_corners=True
    )
    ab = out[0, :, 0]
    return ab[0].reshape(*lead, 1), ab[1].reshape(*lead, 1)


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


# ----------------------------------------------------------------------------- checks


def _check_last_dim(name: str, x: torch.Tensor, size: int) -> None:
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor. Got {type(x).__name__}")
    if x.dim() < 1 or x.shape[-1] != size:
        raise ValueError(f"{name} must have shape (..., {size}). Got {tuple(x.shape)}")


def _check_scalar(name: str, value: float, low: float | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number. Got {value!r}")
    if low is not None and value < low:
        raise ValueError(f"{name} must be >= {low}. Got {value}")
