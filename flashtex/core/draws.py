"""The small random draws of an optimisation run, from one CPU ``torch.Generator``.

A run draws its cameras, light turns, sample indices and SDS noise from one CPU generator
seeded once, and moves what it drew to the device it works on. So a seed gives the same run on
the CPU as on CUDA (the same numbers, made by the same generator), and the numbers that steer
Python (a seed, an angle) come from CPU tensors: reading them is no device round trip.

Example:
    >>> g = torch.Generator().manual_seed(0)
    >>> round(uniform(g, 0.0, 360.0), 3), integer(g, 10)
    (178.652, 9)
"""

from __future__ import annotations

import torch


def uniform(generator: torch.Generator, low: float = 0.0, high: float = 1.0) -> float:
    """One float, uniform in [low, high)."""
    return low + (high - low) * float(torch.rand(1, generator=generator, device="cpu"))


def integer(generator: torch.Generator, high: int) -> int:
    """One int, uniform in [0, high)."""
    return int(torch.randint(0, high, (1,), generator=generator, device="cpu"))


def normal(
    shape: tuple[int, ...] | torch.Size, generator: torch.Generator, device: torch.device | str = "cpu"
) -> torch.Tensor:
    """A float32 tensor of N(0, 1) values of ``shape``, drawn on the CPU and moved to ``device``."""
    return torch.randn(tuple(shape), generator=generator, device="cpu").to(device)


def rand(
    shape: tuple[int, ...] | torch.Size, generator: torch.Generator, device: torch.device | str = "cpu"
) -> torch.Tensor:
    """A float32 tensor of U(0, 1) values of ``shape``, drawn on the CPU and moved to ``device``."""
    return torch.rand(tuple(shape), generator=generator, device="cpu").to(device)
