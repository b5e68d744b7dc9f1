"""The random-weight SD1.5 test models (tests/sd_test_models.py) load through ComfyUI's loaders, in-process.

Checks: the tiny UNet file is detected as SD15 and predicts finite O(1) noise; the tiny ControlNet changes
that prediction and the change depends on the hint; TAESD encodes finite latents with gradients; ComfyUI's
loader nodes find every file where :func:`sd_test_models.populate_models_dir` puts it; the full-size
diffusers-layout ControlNet file loads through ``comfy.controlnet.load_controlnet`` with every key mapped.
"""

from __future__ import annotations

import importlib.util
import logging
import math

import pytest
import sd_test_models as stm
import torch


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """The models here are small: one thread is about as fast as two, and many times faster when another
    process keeps the cores busy (idle OpenMP workers spin). Restored after this module."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def comfy_lib():
    """ComfyUI's ``comfy`` package, imported in-process (not the conftest's ``comfy`` server)."""
    stm.comfy_importable()
    import comfy.controlnet
    import comfy.model_detection
    import comfy.sd
    import comfy.supported_models
    import comfy.utils

    return comfy


@pytest.fixture(scope="module")
def tiny_unet(comfy_lib):
    return stm.tiny_unet_patcher(seed=0)


@pytest.fixture(scope="module")
def tiny_control(comfy_lib):
    return stm.tiny_controlnet(seed=0)


@pytest.fixture(scope="module")
def inputs():
    """One 8x8 latent (a 64x64 image), a text context and two different 64x64 hint images."""
    g = torch.Generator().manual_seed(1)
    x = torch.randn(1, 4, 8, 8, generator=g)
    hint_a = torch.rand(1, 64, 64, 3, generator=g)
    hint_b = torch.rand(1, 64, 64, 3, generator=g)
    return x, stm.random_context(1, seed=2), hint_a, hint_b


@pytest.fixture(scope="module")
def plain_eps(tiny_unet, inputs):
    x, context, _, _ = inputs
    return stm.predict_eps(tiny_unet, x, 1.0, context)


@pytest.fixture(scope="session")
def diffusers_controlnet_file(tmp_path_factory):
    """The full-size random SD1.5 ControlNet in the diffusers layout, written once (0.72 GB; removed)."""
    path = stm.save_diffusers_controlnet(
        tmp_path_factory.mktemp("controlnet") / stm.DIFFUSERS_CONTROLNET_FILE
    )
    yield path
    path.unlink(missing_ok=True)


def test_tiny_unet_file_is_detected_as_sd15(comfy_lib, tmp_path, tiny_unet, inputs, plain_eps):
    path = stm.save_tiny_unet(tmp_path / stm.TINY_UNET_FILE, seed=0)
    sd = comfy_lib.utils.load_torch_file(str(path))
    assert all(v.dtype == torch.float16 for v in sd.values())
    detected = comfy_lib.model_detection.detect_unet_config(sd, "")
    assert {k: detected[k] for k in stm.TINY_UNET_CONFIG} == stm.TINY_UNET_CONFIG

    patcher = comfy_lib.sd.load_diffusion_model(str(path))
    assert type(patcher.model.model_config) is comfy_lib.supported_models.SD15
    n_params = sum(p.numel() for p in patcher.model.diffusion_model.parameters())
    assert 20e6 < n_params < 30e6

    # apply_model takes sigma and returns the denoised x0; eps = (x - x0) / sigma
    x, context, _, _ = inputs
    with torch.no_grad():
        x0 = patcher.model.apply_model(x, torch.ones(1), c_crossattn=context)
    eps = x - x0.float()
    assert eps.shape == x.shape and torch.isfinite(eps).all()
    assert 0.05 < eps.std().item() < 10.0
    # the in-memory patcher has the same weights (up to the file's fp16 rounding), and predict_eps, going
    # through CFGGuider, computes exactly what apply_model does
    assert torch.allclose(plain_eps, eps, atol=0.05 * eps.std().item())
    with torch.no_grad():
        x0_in_memory = tiny_unet.model.apply_model(x, torch.ones(1), c_crossattn=context)
    assert torch.allclose(plain_eps, x - x0_in_memory, atol=1e-5)


def test_tiny_controlnet_changes_prediction_with_hint(
    comfy_lib, tmp_path, tiny_unet, tiny_control, inputs, plain_eps
):
    x, context, hint_a, hint_b = inputs
    assert isinstance(tiny_control, comfy_lib.controlnet.ControlNet)
    with_a = stm.predict_eps(tiny_unet, x, 1.0, context, tiny_control, hint_a)
    with_b = stm.predict_eps(tiny_unet, x, 1.0, context, tiny_control, hint_b)
    assert torch.isfinite(with_a).all() and torch.isfinite(with_b).all()
    scale = plain_eps.abs().mean().item()
    assert (with_a - plain_eps).abs().mean().item() > 0.2 * scale  # the control acts
    assert (with_a - with_b).abs().mean().item() > 0.1 * scale  # ... and depends on the hint

    # the same ControlNet saved as an ldm-layout file and loaded the way ControlNetLoader does
    path = stm.save_tiny_controlnet(tmp_path / stm.TINY_CONTROLNET_FILE, seed=0)
    from_file = comfy_lib.controlnet.load_controlnet(str(path))
    assert isinstance(from_file, comfy_lib.controlnet.ControlNet)
    eps_file = stm.predict_eps(tiny_unet, x, 1.0, context, from_file, hint_a)
    assert torch.allclose(eps_file, with_a, atol=0.05 * scale)


def test_taesd_encodes_finite_latents_with_gradient(comfy_lib, tmp_path):
    vae = stm.taesd_vae(seed=0)
    assert type(vae.first_stage_model).__name__ == "TAESD"
    images = torch.rand(2, 64, 64, 3, generator=torch.Generator().manual_seed(3))
    latents = vae.encode(images)
    assert latents.shape == (2, 4, 8, 8) and torch.isfinite(latents).all()
    assert latents.std().item() > 0.1
    decoded = vae.decode(latents)
    assert decoded.shape == (2, 64, 64, 3) and torch.isfinite(decoded).all()

    x = images.movedim(-1, 1).to(vae.vae_dtype).requires_grad_(True)
    z = vae.first_stage_model.encode(vae.process_input(x))
    z.float().square().mean().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all() and x.grad.abs().sum().item() > 0

    # the plain file for models/vae loads to the same TAESD
    path = stm.save_taesd(tmp_path / stm.TAESD_FILE, seed=0)
    from_file = comfy_lib.sd.VAE(sd=comfy_lib.utils.load_torch_file(str(path)))
    assert type(from_file.first_stage_model).__name__ == "TAESD"
    assert torch.allclose(from_file.encode(images), latents)


def test_comfyui_loader_nodes_find_the_files(comfy_lib, tmp_path, monkeypatch, tiny_unet, inputs):
    nodes = stm.comfy_nodes()
    import folder_paths

    # ComfyUI's nodes.py comes in under its own name; `nodes` stays this pack's package
    assert importlib.util.find_spec("nodes").origin == str(stm.COMFY_DIR.parents[1] / "nodes" / "__init__.py")
    assert hasattr(nodes, "VAELoader")

    paths = stm.populate_models_dir(tmp_path / "models", seed=0)
    for folder in ("diffusion_models", "controlnet", "vae", "vae_approx"):
        monkeypatch.setitem(
            folder_paths.folder_names_and_paths,
            folder,
            ([str(tmp_path / "models" / folder)], folder_paths.supported_pt_extensions),
        )

    (model,) = nodes.UNETLoader().load_unet(stm.TINY_UNET_FILE, "default")
    assert type(model.model.model_config) is comfy_lib.supported_models.SD15
    (control,) = nodes.ControlNetLoader().load_controlnet(stm.TINY_CONTROLNET_FILE)
    assert isinstance(control, comfy_lib.controlnet.ControlNet)

    vae_names = nodes.VAELoader.vae_list(nodes.VAELoader)
    assert stm.TAESD_FILE in vae_names and "taesd" in vae_names
    images = torch.rand(1, 64, 64, 3, generator=torch.Generator().manual_seed(4))
    latents = {}
    for name in (stm.TAESD_FILE, "taesd"):
        (vae,) = nodes.VAELoader().load_vae(name)
        assert type(vae.first_stage_model).__name__ == "TAESD"
        assert math.isclose(vae.first_stage_model.vae_scale.item(), stm.SD15_VAE_SCALE, rel_tol=1e-6)
        latents[name] = vae.encode(images)
    assert torch.allclose(latents[stm.TAESD_FILE], latents["taesd"])

    x, context, hint_a, _ = inputs
    eps = stm.predict_eps(model, x, 1.0, context, control, hint_a)
    assert torch.isfinite(eps).all()
    assert sorted(p.name for p in paths.values()) == sorted(
        [stm.TINY_UNET_FILE, stm.TINY_CONTROLNET_FILE, stm.TAESD_FILE]
        + ["taesd_encoder.safetensors", "taesd_decoder.safetensors"]
    )


def test_full_sd15_unet_config_is_sd15(comfy_lib):
    # shapes only (meta tensors): the full UNet is 3.4 GB in fp32, building it is the benchmark's job
    with torch.device("meta"):
        module = stm._unet_module(stm.SD15_UNET_CONFIG, torch.float32)
    sd = module.state_dict()
    assert sum(v.numel() for v in sd.values()) == 859_520_964
    model_config = comfy_lib.model_detection.model_config_from_unet(sd, "")
    assert type(model_config) is comfy_lib.supported_models.SD15
    assert model_config.unet_config == {**stm.SD15_UNET_CONFIG, **stm.SD15_HEADS}


def test_diffusers_controlnet_file_loads(comfy_lib, diffusers_controlnet_file, tiny_unet, inputs, caplog):
    from safetensors import safe_open

    with safe_open(str(diffusers_controlnet_file), "pt") as f:
        keys = set(f.keys())
        assert f.get_tensor("controlnet_mid_block.weight").dtype == torch.float16
    for key in (
        "controlnet_cond_embedding.conv_in.weight",
        "controlnet_cond_embedding.blocks.5.weight",
        "controlnet_cond_embedding.conv_out.weight",
        "down_blocks.0.resnets.0.conv1.weight",
        "down_blocks.2.attentions.1.transformer_blocks.0.attn2.to_k.weight",
        "mid_block.attentions.0.proj_in.weight",
        "controlnet_down_blocks.11.weight",
        "controlnet_mid_block.weight",
        "time_embedding.linear_1.weight",
        "conv_in.weight",
    ):
        assert key in keys, key
    assert not any(k.startswith(("input_blocks.", "zero_convs.", "up_blocks.")) for k in keys)

    with caplog.at_level(logging.WARNING):
        control = comfy_lib.controlnet.load_controlnet(str(diffusers_controlnet_file))
    assert isinstance(control, comfy_lib.controlnet.ControlNet)
    assert not [r for r in caplog.records if "keys" in r.getMessage()], caplog.text  # leftover / missing keys

    # every tensor arrived where the ldm ControlNet expects it, with the saved values
    loaded = control.control_model.state_dict()
    with torch.device("meta"):
        reference = stm._controlnet_module(stm.SD15_UNET_CONFIG, torch.float32).state_dict()
    assert {k: v.shape for k, v in loaded.items()} == {k: v.shape for k, v in reference.items()}
    names = stm.diffusers_controlnet_key_map(loaded.keys())
    assert set(names.values()) == keys
    with safe_open(str(diffusers_controlnet_file), "pt") as f:
        for ldm_key, tensor in loaded.items():
            assert torch.equal(tensor, f.get_tensor(names[ldm_key]).to(tensor.dtype)), ldm_key
    assert (
        loaded["zero_convs.0.0.weight"].abs().sum() > 0
        and loaded["middle_block_out.0.weight"].abs().sum() > 0
    )

    # runs against the tiny UNet: its residuals do not fit the tiny UNet's skips, ComfyUI only warns
    x, context, hint_a, _ = inputs
    eps = stm.predict_eps(tiny_unet, x, 1.0, context, control, hint_a)
    assert eps.shape == (1, 4, 8, 8) and torch.isfinite(eps).all()
