"""Refusals before a node works: numbers that are not finite or out of range, and requests that
would not fit in memory. Messages name the node and the input; the limits are in docs/limits.md."""

from __future__ import annotations

import functools
import inspect
import math
import os
from collections.abc import Callable

from comfy_api.latest import io


def finite_numbers(execute: Callable) -> Callable:
    """Decorate a node's ``execute`` (under ``@classmethod``): every FLOAT input, typed in a widget
    or coming over a link, must be a finite number in the range its schema declares.

    ComfyUI's own range check lets NaN through (every comparison with NaN is false) and never
    sees linked values; this runs before the node does any work.
    """
    signature = inspect.signature(execute)

    @functools.wraps(execute)
    def run(cls, *args, **kwargs):
        bound = signature.bind(cls, *args, **kwargs).arguments
        values = {**bound, **bound.get(_varkw(signature), {})}
        name, ranges = _float_ranges(cls)
        for key, low, high in ranges:
            value = values.get(key)
            if value is not None and not (math.isfinite(value) and low <= value <= high):
                raise ValueError(f"{name}: {key} must be a finite number in [{low:g}, {high:g}]. Got {value}")
        return execute(cls, *args, **kwargs)

    return run


def _varkw(signature: inspect.Signature) -> str | None:
    return next((p.name for p in signature.parameters.values() if p.kind is p.VAR_KEYWORD), None)


@functools.cache
def _float_ranges(node: type) -> tuple[str, tuple[tuple[str, float, float], ...]]:
    schema = node.define_schema()
    ranges = tuple(
        (i.id, -math.inf if i.min is None else i.min, math.inf if i.max is None else i.max)
        for i in schema.inputs
        if isinstance(i, io.Float.Input)
    )
    return schema.display_name, ranges


def check_memory(device, task: str, work: int, kept: int, lower: str) -> None:
    """Refuse ``task`` before it allocates when it cannot fit: ``work`` bytes at its peak on
    ``device`` (results included), and ``kept`` bytes of results moved to RAM after (counted
    apart only when ``device`` is a GPU). :mod:`flashtex.core.budget` makes the estimates.

    Free memory is ComfyUI's figure for the device, after ComfyUI unloaded the models it can, and
    at most ``FLASHTEX_MEMORY_BUDGET`` (e.g. ``16GiB``) when that is set.
    """
    import comfy.model_management as mm
    import torch

    from ..flashtex.core.budget import check_fits

    device, host = torch.device(device), torch.device("cpu")
    needs = [(host, max(work, kept))] if device.type == "cpu" else [(device, work), (host, kept)]
    for dev, need in needs:
        if need > _free_memory(dev):
            mm.free_memory(need, dev)
        memory = "RAM" if dev.type == "cpu" else f"memory on {dev}"
        check_fits(task, need, _free_memory(dev), memory, lower)


def _free_memory(device) -> int:
    import comfy.model_management as mm

    from ..flashtex.core.budget import parse_bytes

    free = int(mm.get_free_memory(device))
    cap = os.environ.get("FLASHTEX_MEMORY_BUDGET", "").strip()
    return min(free, parse_bytes(cap)) if cap else free
