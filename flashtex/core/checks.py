"""Input checks shared by the public functions of :mod:`flashtex`.

One family: each check raises ``ValueError`` (or ``TypeError`` for a wrong type) naming the
argument, what was expected and what came, ending "Got <value>". The message is only formatted on
failure, so the checks cost next to nothing on the happy path (as in kornia, where building the
message dominated eager runtime).

Shape patterns (:func:`check_shape`) are sequences of dims:

* an int must match that axis exactly;
* any other string (``"V"``, ``"H"``) is a free dim, documenting what the axis holds;
* ``"*"`` as the first entry stands for any number of leading dims (none included), so
  ``("*", 3)`` accepts ``(3,)``, ``(N, 3)`` and ``(B, H, W, 3)``. Messages write it as ``...``.

Example:
    >>> check_shape("dirs", torch.zeros(2, 5, 3), ("*", 3))
    >>> check_shape("dirs", torch.zeros(5, 2), ("*", 3))
    Traceback (most recent call last):
        ...
    ValueError: dirs must have shape (..., 3). Got (5, 2)
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import numpy as np
import torch

ArrayLike = np.ndarray | torch.Tensor


def check_tensor(name: str, x: object) -> None:
    """Check that ``x`` is a ``torch.Tensor``; raise ``TypeError`` naming its type if not.

    Example:
        >>> check_tensor("roughness", 0.5)
        Traceback (most recent call last):
            ...
        TypeError: roughness must be a torch.Tensor. Got float
    """
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor. Got {type(x).__name__}")


def _shape_matches(shape: tuple[int, ...], dims: Sequence[int | str]) -> bool:
    if len(dims) and dims[0] == "*":
        dims = dims[1:]
        if len(shape) < len(dims):
            return False
        shape = shape[len(shape) - len(dims) :]
    elif len(shape) != len(dims):
        return False
    return all(isinstance(d, str) or int(d) == s for d, s in zip(dims, shape, strict=True))


def check_shape(name: str, x: ArrayLike, dims: Sequence[int | str]) -> None:
    """Check the shape of an array or tensor against a pattern (module docstring).

    Args:
        name: the argument's name, for the message.
        x: a ``torch.Tensor`` or ``np.ndarray``.
        dims: the pattern: ints match exactly, strings are free, a leading ``"*"`` takes any
            number of leading dims.

    Raises:
        TypeError: ``x`` has no shape (not an array or tensor).
        ValueError: the shape does not match; the message states expected and actual shapes.

    Example:
        >>> check_shape("v_pos", np.zeros((4, 3)), ("V", 3))
        >>> check_shape("t_pos_idx", np.zeros((4, 2)), ("F", 3))
        Traceback (most recent call last):
            ...
        ValueError: t_pos_idx must have shape (F, 3). Got (4, 2)
    """
    shape = getattr(x, "shape", None)
    if shape is None:
        raise TypeError(f"{name} must be an array or tensor. Got {type(x).__name__}")
    if _shape_matches(tuple(shape), dims):
        return
    want = ", ".join("..." if d == "*" else str(d) for d in dims) + ("," if len(dims) == 1 else "")
    raise ValueError(f"{name} must have shape ({want}). Got {tuple(shape)}")


def check_same_device(name_a: str, a: torch.Tensor, name_b: str, b: torch.Tensor) -> None:
    """Check that two tensors are on one device; the message names both devices.

    Example:
        >>> check_same_device("dirs", torch.zeros(1, 3), "roughness", torch.zeros(1, 1))
        >>> check_same_device("dirs", torch.zeros(1, 3), "the light", torch.zeros(1, device="meta"))
        Traceback (most recent call last):
            ...
        ValueError: dirs is on cpu but the light is on meta; move one with .to(device)
    """
    if a.device != b.device:
        raise ValueError(
            f"{name_a} is on {a.device} but {name_b} is on {b.device}; move one with .to(device)"
        )


def check_broadcast_inputs(**tensors: tuple[torch.Tensor, int]) -> None:
    """Check the inputs of a pointwise function: each ``name=(tensor, channels)`` must be a tensor
    of shape ``(..., channels)``, and the leading shapes ``...`` of all of them must broadcast.

    Example:
        >>> check_broadcast_inputs(normal=(torch.zeros(4, 3), 3), metallic=(torch.zeros(4, 1), 1))
        >>> check_broadcast_inputs(normal=(torch.zeros(4, 3), 3), metallic=(torch.zeros(5, 1), 1))
        Traceback (most recent call last):
            ...
        ValueError: leading dimensions must broadcast. Got normal (4, 3), metallic (5, 1)
    """
    for name, (x, channels) in tensors.items():
        check_tensor(name, x)
        check_shape(name, x, ("*", channels))
    try:
        torch.broadcast_shapes(*(x.shape[:-1] for x, _ in tensors.values()))
    except RuntimeError:
        shapes = ", ".join(f"{k} {tuple(x.shape)}" for k, (x, _) in tensors.items())
        raise ValueError(f"leading dimensions must broadcast. Got {shapes}") from None


def check_finite(name: str, x: ArrayLike) -> None:
    """Check that ``x`` holds no NaN or infinity.

    Example:
        >>> check_finite("latlong", torch.tensor([1.0, float("nan")]))
        Traceback (most recent call last):
            ...
        ValueError: latlong holds NaN or infinite values
    """
    ok = bool(torch.isfinite(x).all()) if isinstance(x, torch.Tensor) else bool(np.isfinite(x).all())
    if not ok:
        raise ValueError(f"{name} holds NaN or infinite values")


def check_number(name: str, value: object, low: float | None = None) -> None:
    """Check that a scalar setting is a finite real number (not a bool), at least ``low`` if given.

    Example:
        >>> check_number("intensity", 2.0, low=0.0)
        >>> check_number("rotation_deg", float("inf"))
        Traceback (most recent call last):
            ...
        ValueError: rotation_deg must be a finite number. Got inf
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number. Got {value!r}")
    if low is not None and value < low:
        raise ValueError(f"{name} must be >= {low}. Got {value}")


def check_range(name: str, value: float, low: float, high: float) -> None:
    """Check ``low <= value <= high`` for a scalar setting.

    Example:
        >>> check_range("size", 512, 2, 256)
        Traceback (most recent call last):
            ...
        ValueError: size must be in [2, 256]. Got 512
    """
    if not (low <= value <= high):
        raise ValueError(f"{name} must be in [{low}, {high}]. Got {value}")


def check_choice(name: str, value: str, choices: Sequence[str]) -> None:
    """Check that a string setting is one of ``choices``.

    Example:
        >>> check_choice("mode", "normals", ["depth", "normal"])
        Traceback (most recent call last):
            ...
        ValueError: mode must be one of ['depth', 'normal']. Got 'normals'
    """
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}. Got {value!r}")
