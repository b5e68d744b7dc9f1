"""Input checks shared by the public functions of :mod:`flashtex`.

Each check raises ``ValueError`` or ``TypeError`` naming the argument, what was expected and what
came. The message is only formatted on failure, so the checks cost nothing on the happy path.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import numpy as np
import torch

ArrayLike = np.ndarray | torch.Tensor


def check_shape(name: str, x: ArrayLike, dims: Sequence[int | str]) -> None:
    """Check that ``x`` has ``len(dims)`` axes; an int in ``dims`` must match, a str is free.

    Example:
        >>> check_shape("v_pos", np.zeros((4, 3)), ("V", 3))
    """
    shape = tuple(x.shape)
    if len(shape) == len(dims) and all(
        isinstance(d, str) or int(d) == s for d, s in zip(dims, shape, strict=True)
    ):
        return
    want = "(" + ", ".join(str(d) for d in dims) + ")"
    raise ValueError(f"{name} must have shape {want}. Got {shape}")


def check_finite(name: str, x: ArrayLike) -> None:
    """Check that ``x`` holds no NaN or infinity."""
    ok = bool(torch.isfinite(x).all()) if isinstance(x, torch.Tensor) else bool(np.isfinite(x).all())
    if not ok:
        raise ValueError(f"{name} holds NaN or infinite values")


def check_range(name: str, value: float, low: float, high: float) -> None:
    """Check ``low <= value <= high`` for a scalar setting."""
    if not (low <= value <= high):
        raise ValueError(f"{name} must be in [{low}, {high}]. Got {value}")


def check_choice(name: str, value: str, choices: Sequence[str]) -> None:
    """Check that a string setting is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}. Got {value!r}")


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
