"""ComfyUI imported into the test process (for adapter unit tests and benchmarks, not nodes).

ComfyUI's own top-level ``nodes`` module would clash with this repository's ``nodes`` package,
so the adapter module is loaded from its file under a private name; it imports only comfy.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

from sd_test_models import comfy_importable

REPO = Path(__file__).resolve().parents[1]


def guidance_module() -> ModuleType:
    """``nodes/_guidance.py`` (ComfyGuidance, SDSControl, apply_controlnet), imported with comfy."""
    comfy_importable()
    name = "flashtex_nodes_guidance"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, REPO / "nodes" / "_guidance.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]
