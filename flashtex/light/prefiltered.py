"""Environment light for split-sum image-based lighting, in plain torch (CPU or CUDA).

The light is a lat-long (equirectangular) HDR image, prefiltered once at construction into

* an irradiance map for diffuse shading (cosine convolution), and
* :data:`SPECULAR_LEVELS` GGX-prefiltered maps at roughness levels from :data:`MIN_ROUGHNESS` to 1,
  the first factor of the split-sum specular term (Karis 2013, with n = v = r),

plus a fixed 2D table (:func:`flashtex.light.ggx.fg_table`) over ``(n.v, roughness)`` for the second
factor. The shading model that combines them is :func:`flashtex.render.shading.shade`; the GGX terms it
uses (D, G, F) are defined once in :mod:`flashtex.light.ggx`, so that the prefilter, the table and the
BRDF cannot disagree.

Both prefilters are exact discrete convolutions over every texel of a downsampled copy of the map,
not sampled: a kernel of the angle between two directions couples two rows of a lat-long map by
a circular convolution along u, so real FFTs along u make the whole sphere cheap (about 0.2 s for
a 512 x 256 map on two CPU cores), noise-free, and any lobe width (GGX tails included) costs the
same.

Conventions:

* World: right-handed, +Y up (glTF). The front camera sits on +Z and looks down -Z.
* Lat-long image: ``(H, 2H, 3)`` float32 linear HDR in the layout of :mod:`flashtex.light.latlong`
  (row 0 straight up, the image centre +X, u = 0.75 +Z: Blender's and three.js's layout);
  lookups are bilinear, wrapping in u, clamped in v.
* Rotation: ``rotation_deg`` turns the environment about +Y, counter-clockwise seen from above,
  as :func:`flashtex.render.cameras.rotation_y`: the rotated light seen in direction ``d`` is the
  unrotated map at ``rotation_y(-rotation_deg) @ d``. Rotating the light by +a therefore looks
  the same as rotating the object by -a. Rotation is a shift in u: nothing is re-prefiltered.
"""

from __future__ import annotations

import copy
import math

import torch
import torch.nn.functional as F

from ..core.checks import check_broadcast_inputs, check_finite, check_number, check_same_device
from .latlong import _pad_wrap, _sample, _wrapped_uv, latlong_solid_angle, latlong_to_dir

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
SPECULAR_HEIGHT = 128  # rows of the stored specular levels (texel 1.4 degrees)
IRRADIANCE_HEIGHT = 64  # rows of the irradiance map (and of the copy it is convolved from)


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
        check_number("intensity", intensity, low=0.0)
        check_number("rotation_deg", rotation_deg)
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
        check_number("angle_deg", angle_deg)
        out = copy.copy(self)
        out.rotation_deg = self.rotation_deg + float(angle_deg)
        return out

    def scaled(self, factor: float) -> EnvironmentLight:
        """This light with its intensity multiplied by ``factor`` >= 0."""
        check_number("factor", factor, low=0.0)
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
        check_broadcast_inputs(dirs=(dirs, 3))
        check_same_device("dirs", dirs, "the light", self._radiance)
        out = _sample(self._radiance, dirs.reshape(-1, 3), self._u_shift) * self.intensity
        return out.reshape(*dirs.shape[:-1], 3)

    def diffuse(self, normals: torch.Tensor) -> torch.Tensor:
        """Irradiance / pi for ``normals`` (..., 3) unit world -> (..., 3): the cosine-weighted mean
        radiance over the hemisphere, so a Lambert surface shades as ``albedo * diffuse(n)``."""
        check_broadcast_inputs(normals=(normals, 3))
        check_same_device("normals", normals, "the light", self._radiance)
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
        if not isinstance(roughness, torch.Tensor) and isinstance(dirs, torch.Tensor):
            roughness = torch.full((1,), float(roughness), dtype=dirs.dtype, device=dirs.device)
        check_broadcast_inputs(dirs=(dirs, 3), roughness=(roughness, 1))
        check_same_device("dirs", dirs, "the light", self._radiance)
        check_same_device("roughness", roughness, "dirs", dirs)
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

    def __repr__(self) -> str:
        return (
            f"EnvironmentLight({2 * self.height}x{self.height}, intensity={self.intensity:g}, "
            f"rotation_deg={self.rotation_deg:g}, device={self.device})"
        )
