"""ComfyUI imported into the test process (for adapter unit tests and benchmarks, not nodes).

ComfyUI's own top-level ``nodes`` module would clash with this repository's ``nodes`` package,
so the adapter module is loaded from its file under a private name; it imports only comfy.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]


def add_comfy_to_path() -> None:
    """Make ``import comfy`` work (ComfyUI from .venv/comfyui, made by scripts/setup.sh)."""
    from sd_test_models import comfy_importable

    comfy_importable()


def guidance_module() -> ModuleType:
    """``nodes/_guidance.py`` (ComfyGuidance, SDSControl, apply_controlnet), imported with comfy."""
    add_comfy_to_path()
    name = "flashtex_nodes_guidance"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, REPO / "nodes" / "_guidance.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]
