"""What a rasteriser returns (:class:`Visibility`) and what is done with it: interpolation, downsampling.

Conventions are those of :mod:`flashtex.render.raster`; every backend fills the same
:class:`Visibility`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..core.checks import check_finite, check_shape

NEAR_DEPTH = 1e-3


MAX_RESOLUTION = 16384


_KEY_EMPTY = torch.iinfo(torch.int64).max


@dataclass(frozen=True)
class Visibility:
    """What each pixel centre of N views sees (conventions in the module docstring).

    Attributes:
        face: (N, H, W) int64 triangle index, -1 where no surface.
        bary: (N, H, W, 3) float32 perspective-correct barycentrics of the pixel centre in that
            triangle, in [0, 1] and summing to 1 on the surface, 0 in the background.
        depth: (N, H, W) float32 depth along each camera's viewing axis (``-z_cam``), 0 in the
            background.
    """

    face: torch.Tensor
    bary: torch.Tensor
    depth: torch.Tensor

    def mask(self) -> torch.Tensor:
        """(N, H, W) bool, True where a surface is seen."""
        return self.face >= 0


def interpolate(attr: torch.Tensor, t_pos_idx: torch.Tensor, vis: Visibility) -> torch.Tensor:
    """Interpolate per-vertex attributes at every pixel: ``sum_k bary_k * attr[t_pos_idx[face, k]]``.

    Differentiable with respect to ``attr`` (a gather and a weighted sum); the background is 0.

    Args:
        attr: (V, C) float per-vertex attribute (positions, normals, UVs, ...).
        t_pos_idx: (F, 3) integer indices, the ones ``vis`` was rasterised with.
        vis: the :class:`Visibility` of N views.

    Returns:
        (N, H, W, C) tensor of ``attr``'s dtype on ``vis``'s device.

    Raises:
        ValueError: on wrong shapes.

    Example:
        >>> bary = torch.tensor([[[[0.25, 0.25, 0.5]]]])
        >>> vis = Visibility(torch.zeros(1, 1, 1, dtype=torch.int64), bary, torch.ones(1, 1, 1))
        >>> interpolate(torch.tensor([[0.0], [4.0], [8.0]]), torch.tensor([[0, 1, 2]]), vis)
        tensor([[[[5.]]]])
    """
    check_shape("attr", attr, ("V", "C"))
    check_shape("t_pos_idx", t_pos_idx, ("F", 3))
    check_shape("vis.bary", vis.bary, (*vis.face.shape, 3))
    mask = vis.mask()
    corner = t_pos_idx.to(device=vis.face.device, dtype=torch.int64)[vis.face.clamp(min=0)]  # (N,H,W,3)
    values = attr.to(vis.face.device)[corner]  # (N, H, W, 3, C)
    out = (vis.bary.to(attr.dtype)[..., None] * values).sum(dim=-2)
    return torch.where(mask[..., None], out, torch.zeros((), dtype=out.dtype, device=out.device))


def downsample(image: torch.Tensor, factor: int) -> torch.Tensor:
    """Box-filter an image rendered at ``factor`` times the resolution: supersampling.

    Anti-aliasing recipe: ``rasterize`` at ``(H * s, W * s)``, shade every sample, then
    ``downsample(shaded, s)``; averaging a mask the same way gives fractional coverage.

    Args:
        image: (N, H * s, W * s, C) float image.
        factor: s >= 1; both image sizes must be multiples of it.

    Returns:
        (N, H, W, C) the mean of each s x s block.

    Raises:
        ValueError: on a bad shape or factor. TypeError: for a non-float image.

    Example:
        >>> downsample(torch.arange(4.0).reshape(1, 2, 2, 1), 2)
        tensor([[[[1.5000]]]])
    """
    check_shape("image", image, ("N", "H", "W", "C"))
    if not image.is_floating_point():
        raise TypeError(f"image must be a float tensor. Got {image.dtype}")
    if int(factor) != factor or factor < 1:
        raise ValueError(f"factor must be an integer >= 1. Got {factor}")
    s = int(factor)
    n, h, w, c = image.shape
    if h % s or w % s:
        raise ValueError(f"image height and width must be multiples of factor {s}. Got {h} x {w}")
    return image.reshape(n, h // s, s, w // s, s, c).mean(dim=(2, 4))


def check_mesh(v_pos: torch.Tensor, t_pos_idx: torch.Tensor) -> None:
    """Check ``v_pos`` (V, 3) float, finite, and ``t_pos_idx`` (F, 3) integer indices in [0, V).

    Raises:
        TypeError: a wrong dtype. ValueError: a wrong shape, NaN/inf, or indices out of range.
    """
    check_shape("v_pos", v_pos, ("V", 3))
    check_shape("t_pos_idx", t_pos_idx, ("F", 3))
    if not v_pos.is_floating_point():
        raise TypeError(f"v_pos must be a float tensor. Got {v_pos.dtype}")
    if t_pos_idx.is_floating_point() or t_pos_idx.is_complex() or t_pos_idx.dtype == torch.bool:
        raise TypeError(f"t_pos_idx must be an integer tensor. Got {t_pos_idx.dtype}")
    check_finite("v_pos", v_pos)
    if t_pos_idx.numel():
        lo, hi = torch.stack([t_pos_idx.min(), t_pos_idx.max()]).tolist()  # one read-back
        if lo < 0 or hi >= v_pos.shape[0]:
            raise ValueError(
                f"t_pos_idx must index the {v_pos.shape[0]} vertices of v_pos. Got indices in [{lo}, {hi}]"
            )


def _empty_visibility(n: int, height: int, width: int, device: torch.device) -> tuple:
    face = torch.full((n, height, width), -1, dtype=torch.int64, device=device)
    bary = torch.zeros((n, height, width, 3), dtype=torch.float32, device=device)
    depth = torch.zeros((n, height, width), dtype=torch.float32, device=device)
    return face, bary, depth


def _as_numpy(x, dtype) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.ascontiguousarray(x, dtype=dtype)
