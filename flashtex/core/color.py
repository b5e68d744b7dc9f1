"""The sRGB transfer function (IEC 61966-2-1), both ways, for numpy arrays and torch tensors.

Colours are linear everywhere inside :mod:`flashtex`; sRGB appears only in files (PNG, 8-bit
textures, vertex colours) and in display images (references, previews).
"""

from __future__ import annotations

import numpy as np
import torch


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """Linear values -> sRGB-encoded, both in [0, 1] (input clamped)."""
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """sRGB-encoded values -> linear, both in [0, 1] (input clamped); inverse of :func:`linear_to_srgb`."""
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))


def linear_to_srgb_torch(x: torch.Tensor) -> torch.Tensor:
    """:func:`linear_to_srgb` for tensors, differentiable (clamped below to keep the gradient finite)."""
    x = x.clamp(0.0, 1.0)
    return torch.where(x <= 0.0031308, 12.92 * x, 1.055 * x.clamp(min=1e-8) ** (1 / 2.4) - 0.055)


def srgb_to_linear_torch(x: torch.Tensor) -> torch.Tensor:
    """:func:`srgb_to_linear` for tensors (input clamped to [0, 1])."""
    x = x.clamp(0.0, 1.0)
    return torch.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def linear_to_display(rgb: torch.Tensor, exposure: float = 1.0) -> torch.Tensor:
    """Linear HDR -> display sRGB in [0, 1]: scale by ``exposure``, clamp to [0, 1], sRGB transfer.

    Args:
        rgb: (..., C) linear HDR (any shape; typically (B, H, W, 3)).
        exposure: a linear scale applied before the clamp.

    Returns:
        Display sRGB in [0, 1], the shape and dtype of ``rgb``; differentiable.

    Example:
        >>> linear_to_display(torch.tensor([0.0, 0.5, 4.0]), exposure=2.0)
        tensor([0.0000, 1.0000, 1.0000])
    """
    return linear_to_srgb_torch(rgb * exposure)
