"""GGX microfacet terms (D, G, F), their sampling, and the split-sum FG table.

One definition for the prefilter of :class:`flashtex.light.prefiltered.EnvironmentLight`, the FG
table (:func:`fg_table`, :func:`fg_lookup`) and :func:`flashtex.render.shading_reference.brdf_ggx`,
so that the three cannot disagree.

Conventions:

* Roughness is perceptual roughness ``r`` in [0, 1]; GGX ``alpha = r^2`` (:func:`ggx_alpha`).
* Cosines (``n_dot_h``, ``n_dot_v``, ``v_dot_h`` ...) are of unit vectors; the Smith terms take
  cosines > 0. Local frames have +z along the normal.
* Fresnel is Schlick's, ``F = F0 + (1 - F0) (1 - v.h)^5``; the split-sum specular integral is
  ``F0 A + B`` with ``(A, B)`` from :func:`fg_lookup`.
"""

from __future__ import annotations

import functools
import math

import torch
import torch.nn.functional as F

from ..core.checks import check_broadcast_inputs, check_range

_FG_SAMPLES = 1024


# ----------------------------------------------------------------------------- microfacet terms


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


# ----------------------------------------------------------------------------- sampling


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


# ----------------------------------------------------------------------------- FG table


def fg_table(size: int = 32) -> torch.Tensor:
    """The split-sum second factor for the GGX BRDF of :mod:`flashtex.render.shading`.

    For Schlick Fresnel ``F = F0 + (1 - F0)(1 - v.h)^5`` the hemispherical integral of the specular
    BRDF times n.l is ``F0 A + B``, with ``A = int f/F (1 - (1 - v.h)^5) n.l`` and
    ``B = int f/F (1 - v.h)^5 n.l``. Integrated once (cached) with the same D, G and F as
    :func:`flashtex.render.shading_reference.brdf_ggx` (:func:`ggx_d`, :func:`smith_g`,
    :func:`fresnel_schlick`),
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
    check_broadcast_inputs(n_dot_v=(n_dot_v, 1), roughness=(roughness, 1))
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
