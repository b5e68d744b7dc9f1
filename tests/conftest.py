"""Shared fixtures: a real ComfyUI server with this pack loaded, and small test meshes."""

from __future__ import annotations

import pytest
import torch
from comfy_server import PACK_LINK_NAME, ComfyServer

# The library's render, optimise, SDS and bake tests take ``device``: the CPU always, and CUDA
# too where the machine has it (kornia's conftest habit).
DEVICES = ["cpu", *(["cuda"] if torch.cuda.is_available() else [])]


@pytest.fixture(params=DEVICES)
def device(request) -> torch.device:
    return torch.device(request.param)


PACK_NODES = (
    "FlashTexLoadMesh",
    "FlashTexEnvironmentLight",
    "FlashTexViews",
    "FlashTexExportViews",
    "FlashTexLoadReferenceViews",
    "FlashTexRenderLightCondition",
    "FlashTexGridSplit",
    "FlashTexGridCombine",
    "FlashTexProceduralTexture",
    "FlashTexBakeUV",
    "FlashTexExportGLB",
    "FlashTexRenderTurntable",
    "FlashTexHashGridTexture",
    "FlashTexSDSOptimize",
    "FlashTexSDSOptimizeV2",
    "FlashTexSDSGuidance",
    "FlashTexStage2Settings",
    "FlashTexTextEncode",
    "FlashTexRenderViews",
    "FlashTexLightControlNetApply",
    "FlashTexMeshMaterial",
)


@pytest.fixture(scope="session")
def comfy(tmp_path_factory) -> ComfyServer:
    """One ComfyUI server for the session; fails if any of the pack's nodes did not register."""
    # The memory budget of a 24 GiB machine, so refusals of oversized requests are the same on
    # machines with more memory (the limit never binds below what this machine has free).
    server = ComfyServer(tmp_path_factory.mktemp("comfy"), env={"FLASHTEX_MEMORY_BUDGET": "24GiB"})
    server.start()
    try:
        info = server.object_info()
        missing = [n for n in PACK_NODES if n not in info]
        log = server.log_tail(400)
        failed = [
            line
            for line in log.splitlines()
            if ("IMPORT FAILED" in line or "Error while calling comfy_entrypoint" in line)
            and PACK_LINK_NAME in line
        ]
        if missing or failed:
            pytest.fail(f"pack nodes missing from /object_info: {missing}\n{log}")
        yield server
    finally:
        server.stop()
