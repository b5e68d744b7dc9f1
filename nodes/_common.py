"""Glue shared by the node adapters: error wording, progress, socket types."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator

import torch
from comfy_api.latest import io

from ..flashtex.core.threads import thread_count

MESH = io.Custom("FLASHTEX_MESH")
TEXTURE = io.Custom("FLASHTEX_TEXTURE")
BAKED = io.Custom("FLASHTEX_BAKED")

CATEGORY = "FlashTex"


def input_file_digest(name: str) -> str:
    """Content hash of a file in ComfyUI's input folder ("" when missing: validation reports it).

    Used as ``fingerprint_inputs`` so an edited file re-executes the node."""
    import folder_paths

    from ..flashtex.core.paths import file_digest, resolve_inside

    try:
        return file_digest(resolve_inside(folder_paths.get_input_directory(), name))
    except (OSError, ValueError):
        return ""


def input_file_problem(name: str) -> str | None:
    """Why ``name`` is not a file in ComfyUI's input folder, with the fix, or None when it is
    (what a loader's ``validate_inputs`` says, after its node's name)."""
    import folder_paths

    from ..flashtex.core.paths import resolve_inside

    try:
        path = resolve_inside(folder_paths.get_input_directory(), name)
    except ValueError as exc:
        return f"{exc}; choose a file from the list or upload one"
    if not os.path.isfile(path):
        return f"{name!r} is not in the input folder; upload it first"
    return None


@contextlib.contextmanager
def node_errors(display_name: str) -> Iterator[None]:
    """Re-raise library errors with the node's name in front: the message is what artists see."""
    try:
        yield
    except (ValueError, RuntimeError, OSError) as exc:
        import torch

        # torch.OutOfMemoryError is torch >= 2.5; torch.cuda's name for it exists in 2.4 too.
        if isinstance(exc, torch.cuda.OutOfMemoryError) or str(exc).startswith(display_name):
            # ComfyUI handles OOM itself (frees models, reports it): keep the type.
            raise
        kind = ValueError if isinstance(exc, ValueError) else RuntimeError
        raise kind(f"{display_name}: {exc}") from exc


@contextlib.contextmanager
def work_device() -> Iterator:
    """The device ComfyUI's own nodes compute on (``--cpu``: the CPU, with torch's threads capped
    at the cores this process may use, :mod:`flashtex.core.threads`); the VRAM the node used is
    handed back when the block ends. Results go to :func:`keep_device` for ComfyUI's cache."""
    import comfy.model_management

    device = comfy.model_management.get_torch_device()
    threads = torch.get_num_threads()
    # On the CPU, no more threads than the cores a container's quota or affinity gives.
    capped = thread_count(threads) if device.type == "cpu" else threads
    if capped != threads:
        torch.set_num_threads(capped)
    try:
        yield device
    finally:
        if capped != threads:
            torch.set_num_threads(threads)
        comfy.model_management.soft_empty_cache()


def keep_device():
    """Where node outputs live between nodes (ComfyUI's intermediate device, the CPU by default),
    so cached results hold no VRAM."""
    import comfy.model_management

    return comfy.model_management.intermediate_device()


def progress(total: int) -> Callable[..., None]:
    """An ``on_step(done, total, preview=None)`` callback that drives ComfyUI's progress bar;
    ``preview`` is an optional (H, W, 3) display image shown on the node.

    Each update also raises ComfyUI's interrupt exception when the user pressed cancel.
    """
    import comfy.model_management
    import comfy.utils

    from ..flashtex.core.preview import to_pil

    bar = comfy.utils.ProgressBar(total)

    def on_step(done: int, total_now: int, preview=None) -> None:
        comfy.model_management.throw_exception_if_processing_interrupted()
        bar.update_absolute(done, total_now, None if preview is None else ("JPEG", to_pil(preview), 512))

    return on_step


LIGHT = io.Custom("FLASHTEX_LIGHT")
VIEWS = io.Custom("FLASHTEX_VIEWS")
CONTROL = io.Custom("FLASHTEX_SDS_CONTROL")
SDS_GUIDANCE = io.Custom("FLASHTEX_SDS_GUIDANCE")
STAGE2_SETTINGS = io.Custom("FLASHTEX_STAGE2_SETTINGS")
