"""The example API workflows that need model files, run end to end on a server of their own whose
models folder holds tiny random-weight stand-ins under the real file names (a tiny SD1.5
checkpoint as both v1-5-pruned-emaonly and DreamShaper_8_pruned, a full-size diffusers-layout
ControlNet as lightcontrolnet.safetensors, a single-file .pth ControlNet as the depth one, TAESD
in vae_approx). Only sizes and step counts are lowered; the files themselves are not edited.

A separate server: the session one must keep lacking these files (tests/client/test_batch.py checks the
missing-file report against it).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import sd_test_models
from comfy_server import ComfyServer
from gltf_check import assert_valid
from graphs import speed_up
from meshes import write_painted_box

API_DIR = Path(__file__).resolve().parents[2] / "workflows" / "api"
MODEL_WORKFLOWS = ("flashtex_relightable.json", "flashtex_depth.json", "flashtex_dreamshaper.json")


@pytest.fixture(scope="module")
def model_server(tmp_path_factory):
    base = tmp_path_factory.mktemp("model_server")
    models = base / "models"
    ckpt = sd_test_models.save_tiny_checkpoint(models / "checkpoints" / "v1-5-pruned-emaonly.safetensors")
    (models / "checkpoints" / "DreamShaper_8_pruned.safetensors").symlink_to(ckpt)
    sd_test_models.save_diffusers_controlnet(models / "controlnet" / "lightcontrolnet.safetensors")
    sd_test_models.save_tiny_controlnet_pth(models / "controlnet" / "control_v11f1p_sd15_depth.pth")
    sd_test_models.save_taesd_vae_approx(models / "vae_approx")
    server = ComfyServer(base)
    server.start()
    try:
        server.mesh_name = server.upload(write_painted_box(base / "chest.glb"))
        yield server
    finally:
        server.stop()


@pytest.mark.parametrize("name", MODEL_WORKFLOWS)
def test_model_workflow_runs_to_a_valid_glb(model_server, name):
    graph = json.loads((API_DIR / name).read_text())
    for node in graph.values():
        if node["class_type"] == "FlashTexLoadMesh":
            node["inputs"]["mesh_file"] = model_server.mesh_name
    result = model_server.run(speed_up(graph), timeout_s=600)
    assert result.ok, result.error_text() + model_server.log_tail(60)
    export = next(k for k, n in graph.items() if n["class_type"] == "FlashTexExportGLB")
    assert_valid(model_server.saved_glb(result, export))
