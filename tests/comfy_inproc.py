"""ComfyUI imported into the test process (for adapter unit tests and benchmarks, not nodes).

ComfyUI's own top-level ``nodes`` module would clash with this repository's ``nodes`` package,
so the adapter module is loaded from its file as ``flashtex_pack.nodes._guidance``, inside a
package named for the repository (as ComfyUI names a custom-node folder), without running the
nodes' ``__init__``; its relative imports of the library then resolve as they do in a server.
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
    for package, folder in (("flashtex_pack", REPO), ("flashtex_pack.nodes", REPO / "nodes")):
        if package not in sys.modules:
            stub = ModuleType(package)
            stub.__path__ = [str(folder)]
            sys.modules[package] = stub
    name = "flashtex_pack.nodes._guidance"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, REPO / "nodes" / "_guidance.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
    return sys.modules[name]
