"""The shipped workflows of the model families beside SD1.5 (SDXL, SD3.5, FLUX.1 [dev], Z-Image),
each run end to end through ``python -m flashtex texture ... --set`` on a server whose models
folder holds random-weight stand-ins under the workflows' file names (tests/family_test_models.py).

SDXL's and SD3.5's checkpoints carry their real text encoders (CLIP-L and CLIP-G at full size, as
ComfyUI requires). ComfyUI builds T5-XXL and Qwen3-4B at full size from any file (4-5B parameters
each), so for FLUX.1 and Z-Image the test swaps the workflow's text-encoder loader for
FlashTexTestTextEncoder (tests/comfy_test_nodes), which builds the same ComfyUI classes small in
memory, and the stand-in diffusion models take that encoder's width. Everything else is the
shipped graph; only sizes and step counts are lowered (tests/graphs.py: speed_up).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import family_test_models as fam
import pytest
import sd_test_models as sd15
from comfy_server import ComfyServer
from gltf_check import assert_valid
from graphs import speed_up
from meshes import write_painted_box

REPO = Path(__file__).resolve().parents[2]
API_DIR = REPO / "workflows" / "api"
TEST_NODES = REPO / "tests" / "comfy_test_nodes"
FAMILY_WORKFLOWS = ("flashtex_sdxl", "flashtex_sd35", "flashtex_flux", "flashtex_zimage_refine")
TINY_T5, TINY_QWEN3 = "tiny_t5.safetensors", "tiny_qwen3.safetensors"
# The text-encoder loaders swapped for small in-memory encoders: class -> the test node's inputs.
SMALL_TEXT_ENCODERS = {
    "DualCLIPLoader": {
        "clip_name1": "clip_l.safetensors", "clip_name2": TINY_T5, "type": "flux",
        "model_options": json.dumps({"t5xxl_model_config": fam.T5_TINY}),
    },
    "CLIPLoader": {
        "clip_name1": TINY_QWEN3, "clip_name2": "none", "type": "lumina2",
        "model_options": json.dumps({"qwen3_4b_model_config": fam.QWEN3_TINY}),
    },
}  # fmt: skip


@pytest.fixture(scope="module")
def family_server(tmp_path_factory):
    base = tmp_path_factory.mktemp("family_server")
    m = base / "models"
    fam.save_sdxl_checkpoint(m / "checkpoints" / "sd_xl_base_1.0.safetensors")
    fam.save_sdxl_control_lora(m / "controlnet" / "control-lora-depth-rank128.safetensors")
    fam.save_sd35_checkpoint(m / "checkpoints" / "sd3.5_large_fp8_scaled.safetensors")
    fam.save_sd35_controlnet(m / "controlnet" / "sd3.5_large_controlnet_depth.safetensors")
    width = fam.TINY_TEXT_WIDTH
    fam.save_flux_dev(m / "diffusion_models" / "flux1-dev.safetensors", context_dim=width)
    fam.save_flux_depth_controlnet(
        m / "controlnet" / "flux-depth-controlnet-v3.safetensors", context_dim=width
    )
    fam.save_flux_vae(m / "vae" / "ae.safetensors")
    fam.save_zimage(m / "diffusion_models" / "z_image_turbo_bf16.safetensors", context_dim=width)
    sd15.save_random_clip_l(m / "text_encoders" / "clip_l.safetensors")
    fam.save_tiny_t5(m / "text_encoders" / TINY_T5)
    fam.save_tiny_qwen3(m / "text_encoders" / TINY_QWEN3)
    sd15.save_tiny_checkpoint(m / "checkpoints" / "v1-5-pruned-emaonly.safetensors")
    sd15.save_diffusers_controlnet(m / "controlnet" / "lightcontrolnet.safetensors")
    for name, channels in (("taesdxl", 4), ("taesd3", 16), ("taef1", 16)):
        fam.save_vae_approx(m / "vae_approx", name, channels)
    (base / "custom_nodes").mkdir(parents=True, exist_ok=True)
    (base / "custom_nodes" / "flashtex_test_nodes").symlink_to(TEST_NODES, target_is_directory=True)
    server = ComfyServer(base)
    server.start()
    try:
        yield server
    finally:
        server.stop()


def small_text_encoders(graph: dict) -> dict:
    for node in graph.values():
        if node["class_type"] in SMALL_TEXT_ENCODERS:
            node["inputs"] = dict(SMALL_TEXT_ENCODERS[node["class_type"]])
            node["class_type"] = "FlashTexTestTextEncoder"
    return graph


@pytest.mark.parametrize("name", FAMILY_WORKFLOWS)
def test_family_workflow_runs_to_a_valid_glb(family_server, name, tmp_path):
    graph = small_text_encoders(speed_up(json.loads((API_DIR / f"{name}.json").read_text())))
    workflow = tmp_path / f"{name}.json"
    workflow.write_text(json.dumps(graph))
    out = tmp_path / f"{name}.glb"
    cmd = [
        sys.executable, "-m", "flashtex", "texture", str(write_painted_box(tmp_path / "chest.glb")),
        "a carved wooden chest", "-o", str(out), "--server", family_server.url, "--workflow", str(workflow),
        "--set", "SDSOptimize.iterations=3", "--set", "Stage2Settings.warmup=1", "--timeout", "1500",
    ]  # fmt: skip
    run = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stdout + run.stderr + family_server.log_tail(80)
    assert_valid(out)
