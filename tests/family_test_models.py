"""Random-weight stand-ins of the model families beside SD1.5, built with ComfyUI's own classes.

Each file is what ComfyUI's loaders detect as its family from the keys and shapes
(``comfy/model_detection.py``), so a workflow loads it exactly as it loads the real download:

* **SDXL** (``supported_models.SDXL``, EPS, 4-channel SDXL latents): a UNet of SDXL's width and
  transformer layout on one resolution level (133.9M parameters; SDXL's match reads model_channels 320,
  linear transformers of depth [0, 0, 2, 2, 10, 10], context 2048 and the 2816-wide ``label_emb``),
  in a checkpoint with both text encoders and the SDXL VAE (:func:`save_sdxl_checkpoint`, 2.1 GB);
  a depth control-LoRA (:func:`save_sdxl_control_lora`), whose ControlNet ComfyUI builds from the
  UNet it is applied to; TAESDXL.
* **SD3.5** (``supported_models.SD3``, CONST flow with shift 3, 16-channel SD3 latents): an MMDiT of
  depth 2 with RMS q/k norms (SD3.5 Large's layout, 2.0M parameters) in a checkpoint with CLIP-L,
  CLIP-G and the 16-channel VAE but no T5 (:func:`save_sd35_checkpoint`, 1.8 GB; ComfyUI's SD3 text
  encoder runs without T5, the context's T5 part then zero); the SD3.5 depth ControlNet in
  Stability's format (:func:`save_sd35_controlnet`), which encodes its hint through the VAE; TAESD3.

**Text encoders have fixed sizes.** ComfyUI builds CLIP-L and CLIP-G from configurations it ships
(``sd1_clip_config.json``, ``clip_config_bigg.json``), so only full-size files load: CLIP-L is
123M parameters, CLIP-G 694.7M (1.4 GB in fp16, ~10 s to encode a prompt on 2 CPU cores). The
checkpoints here carry them at full size with random weights; CLIP-G is stored in the Hugging
Face layout (``...transformer.text_model.*``), which ComfyUI's SDXL loader reads beside the
OpenCLIP one of the real file.

The random init is :mod:`sd_test_models`' (every tensor gets a value: ComfyUI's layers skip their own
init, and a tensor a file lacks keeps whatever memory held, NaN included).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from sd_test_models import (
    COMFY_DIR,
    _controlnet_gain,
    _random_tensors,
    _save,
    _shapes,
    _taesd_gain,
    clip_l_state_dict,
    clip_text_state_dict,
    comfy_importable,
)

# ----------------------------------------------------------------------------------------------------------
# shared parts: CLIP-G, VAEs, TAESD of any channel count

SDXL_VAE_SCALE, SD3_VAE_SCALE, SD3_VAE_SHIFT = 0.13025, 1.5305, 0.0609
FLUX_VAE_SCALE, FLUX_VAE_SHIFT = 0.3611, 0.1159


def clip_g_state_dict(seed: int = 1) -> dict[str, torch.Tensor]:
    """Random CLIP ViT-bigG/14 text encoder (694.7M parameters), Hugging Face keys (``text_model.*``,
    ``text_projection.weight``), fp16 (fp32 would need 2.8 GB)."""
    return clip_text_state_dict("clip_config_bigg.json", seed, torch.float16)


def _vae_ddconfig(z_channels: int) -> dict:
    return {
        "double_z": True, "z_channels": z_channels, "resolution": 256, "in_channels": 3, "out_ch": 3,
        "ch": 128, "ch_mult": [1, 2, 4, 4], "num_res_blocks": 2, "attn_resolutions": [], "dropout": 0.0,
    }  # fmt: skip


def kl_vae_state_dict(z_channels: int, seed: int = 2) -> dict[str, torch.Tensor]:
    """A random KL autoencoder with ldm keys, fp32: 4 channels with ``quant_conv`` (SD1.5 / SDXL's
    layout, 83.7M parameters), 16 without (SD3 / Flux's ``ae``, 83.8M). ComfyUI reads the channel count
    off ``decoder.conv_in``; its scale and shift come from the model's latent format."""
    comfy_importable()
    from comfy.ldm.models.autoencoder import AutoencoderKL, AutoencodingEngine

    dd = _vae_ddconfig(z_channels)
    if z_channels == 4:

        def factory():
            return AutoencoderKL(ddconfig=dd, embed_dim=4)
    else:

        def factory():
            return AutoencodingEngine(
                regularizer_config={"target": "comfy.ldm.models.autoencoder.DiagonalGaussianRegularizer"},
                encoder_config={"target": "comfy.ldm.modules.diffusionmodules.model.Encoder", "params": dd},
                decoder_config={"target": "comfy.ldm.modules.diffusionmodules.model.Decoder", "params": dd},
            )

    return _random_tensors(_shapes(factory), seed, torch.float32)


def taesd_family_state_dict(latent_channels: int, seed: int = 3) -> dict[str, torch.Tensor]:
    """Random TAESD encoder and decoder for ``latent_channels`` (4: taesdxl, 16: taesd3 / taef1), fp32,
    keys ``taesd_encoder.*`` / ``taesd_decoder.*`` without scale or shift."""
    comfy_importable()
    import comfy.taesd.taesd

    def gain(name, shape):
        return 1.0 if shape[0] <= latent_channels else _taesd_gain(name, shape)

    shapes = _shapes(lambda: comfy.taesd.taesd.TAESD(latent_channels=latent_channels))
    shapes = [(k, s) for k, s in shapes if k not in ("vae_scale", "vae_shift")]
    return _random_tensors(shapes, seed, torch.float32, gain)


def save_vae_approx(folder: str | Path, name: str, latent_channels: int, seed: int = 3) -> list[Path]:
    """``<name>_encoder.safetensors`` and ``<name>_decoder.safetensors`` in ``folder`` (ComfyUI's
    ``models/vae_approx``): VAELoader then lists ``name`` (taesdxl, taesd3, taef1) and sets its scale."""
    sd = taesd_family_state_dict(latent_channels, seed)
    out = []
    for part in ("encoder", "decoder"):
        prefix = f"taesd_{part}."
        part_sd = {k[len(prefix) :]: v for k, v in sd.items() if k.startswith(prefix)}
        out.append(_save(part_sd, Path(folder) / f"{name}_{part}.safetensors", None))
    return out


# ----------------------------------------------------------------------------------------------------------
# SDXL

SDXL_UNET_CONFIG: dict = {
    "use_checkpoint": False, "image_size": 32, "out_channels": 4, "use_spatial_transformer": True,
    "legacy": False, "num_classes": "sequential", "adm_in_channels": 2816, "in_channels": 4,
    "model_channels": 320, "num_res_blocks": [2, 2, 2], "transformer_depth": [0, 0, 2, 2, 10, 10],
    "channel_mult": [1, 1, 1], "transformer_depth_middle": -1, "use_linear_in_transformer": True,
    "context_dim": 2048, "transformer_depth_output": [0] * 9,
    "use_temporal_attention": False, "use_temporal_resblock": False,
}  # fmt: skip
SDXL_HEADS = {"num_heads": -1, "num_head_channels": 64}


def sdxl_unet_state_dict(seed: int = 0) -> dict[str, torch.Tensor]:
    """Random weights (fp32) of :data:`SDXL_UNET_CONFIG`: 133.9M parameters, ldm keys, no prefix."""
    comfy_importable()
    import comfy.ldm.modules.diffusionmodules.openaimodel as openaimodel
    import comfy.ops

    def factory():
        return openaimodel.UNetModel(
            **SDXL_UNET_CONFIG, **SDXL_HEADS, dtype=torch.float32, operations=comfy.ops.disable_weight_init
        )

    return _random_tensors(_shapes(factory), seed, torch.float32)


def save_sdxl_checkpoint(path: str | Path, seed: int = 0) -> Path:
    """A single-file SDXL checkpoint for CheckpointLoaderSimple (fp16, 2.1 GB): the UNet
    (``model.diffusion_model.*``), CLIP-L (``conditioner.embedders.0.transformer.text_model.*``), CLIP-G
    (``conditioner.embedders.1.model.transformer.*``) and the 4-channel VAE (``first_stage_model.*``)."""
    sd = {f"model.diffusion_model.{k}": v for k, v in sdxl_unet_state_dict(seed).items()}
    clip_l = clip_l_state_dict(seed)
    sd.update(
        {f"conditioner.embedders.0.transformer.{k}": v for k, v in clip_l.items() if k.startswith("text_")}
    )
    sd = {k: v for k, v in sd.items() if not k.endswith("text_projection.weight")}  # SDXL's CLIP-L has none
    sd.update(
        {f"conditioner.embedders.1.model.transformer.{k}": v for k, v in clip_g_state_dict(seed + 1).items()}
    )
    sd.update({f"first_stage_model.{k}": v for k, v in kl_vae_state_dict(4, seed + 2).items()})
    return _save(sd, path, torch.float16)


def save_sdxl_control_lora(path: str | Path, seed: int = 0) -> Path:
    """A depth control-LoRA for SDXL (Stability's ``control-lora-depth-rank*.safetensors`` kind, fp16):
    ``lora_controlnet`` plus the ControlNet's own layers (hint block, zero convolutions, middle output).
    ComfyUI's ControlLora builds the ControlNet from the UNet it is applied to and takes the rest of
    the weights from it, so the file carries no low-rank deltas (a rank-0 control-LoRA)."""
    comfy_importable()
    import comfy.cldm.cldm
    import comfy.ops

    def factory():
        cfg = {k: v for k, v in SDXL_UNET_CONFIG.items() if k != "out_channels"}
        return comfy.cldm.cldm.ControlNet(
            **cfg,
            **SDXL_HEADS,
            hint_channels=3,
            dtype=torch.float32,
            operations=comfy.ops.disable_weight_init,
        )

    own = ("input_hint_block.", "zero_convs.", "middle_block_out.")
    shapes = [(k, s) for k, s in _shapes(factory) if k.startswith(own)]
    sd = _random_tensors(shapes, seed, torch.float32, _controlnet_gain)
    sd["lora_controlnet"] = torch.tensor([])
    return _save(sd, path, torch.float16)


# ----------------------------------------------------------------------------------------------------------
# SD3.5


def mmdit_config(depth: int = 2, pos_max: int = 32) -> dict:
    """An SD3.5-Large-layout MMDiT (RMS q/k norm) of ``depth`` blocks: hidden 64 * depth, ``depth`` heads,
    16 latent channels, patch 2, context 4096 (CLIP-L + CLIP-G + T5 width), pooled 2048."""
    hidden = 64 * depth
    return {
        "in_channels": 16, "out_channels": 16, "patch_size": 2, "depth": depth, "input_size": None,
        "adm_in_channels": 2048, "pos_embed_max_size": pos_max, "num_patches": pos_max**2,
        "context_embedder_config": {
            "target": "torch.nn.Linear", "params": {"in_features": 4096, "out_features": hidden},
        },
        "qk_norm": "rms", "x_block_self_attn_layers": [], "pos_embed_scaling_factor": None,
    }  # fmt: skip


def mmdit_state_dict(seed: int = 0, depth: int = 2) -> dict[str, torch.Tensor]:
    """Random MMDiT weights (fp32, 2.0M parameters at depth 2) with the real sin-cos ``pos_embed``."""
    comfy_importable()
    import comfy.ops
    from comfy.ldm.modules.diffusionmodules import mmdit

    config = mmdit_config(depth)
    shapes = _shapes(lambda: mmdit.MMDiT(**config, operations=comfy.ops.disable_weight_init))
    sd = _random_tensors([(k, s) for k, s in shapes if k != "pos_embed"], seed, torch.float32)
    table = mmdit.get_2d_sincos_pos_embed(64 * depth, config["pos_embed_max_size"])
    sd["pos_embed"] = torch.from_numpy(np.asarray(table, dtype=np.float32)).unsqueeze(0)
    return sd


def save_sd35_checkpoint(path: str | Path, seed: int = 0) -> Path:
    """A single-file SD3.5 checkpoint without T5 for CheckpointLoaderSimple (fp16, 1.8 GB): the MMDiT
    (``model.diffusion_model.*``), CLIP-L and CLIP-G (``text_encoders.clip_{l,g}.transformer.*``) and
    the 16-channel VAE (``first_stage_model.*``)."""
    sd = {f"model.diffusion_model.{k}": v for k, v in mmdit_state_dict(seed).items()}
    sd.update({f"text_encoders.clip_l.transformer.{k}": v for k, v in clip_l_state_dict(seed).items()})
    sd.update({f"text_encoders.clip_g.transformer.{k}": v for k, v in clip_g_state_dict(seed + 1).items()})
    sd.update({f"first_stage_model.{k}": v for k, v in kl_vae_state_dict(16, seed + 2).items()})
    return _save(sd, path, torch.float16)


def save_sd35_controlnet(path: str | Path, seed: int = 0, depth: int = 2) -> Path:
    """An SD3.5 depth ControlNet in Stability's format (``sd3.5_large_controlnet_depth`` kind, one block,
    fp16): ``control_type`` 2 (depth). Its hidden size must be the MMDiT's; ComfyUI copies the model's
    ``x_embedder`` into it and encodes the hint through the VAE given to the apply node."""
    comfy_importable()
    import comfy.cldm.dit_embedder as dit_embedder
    import comfy.ops

    def factory():
        return dit_embedder.ControlNetEmbedder(
            img_size=None, patch_size=2, in_chans=16, attention_head_dim=64, num_attention_heads=depth,
            adm_in_channels=2048, num_layers=1, main_model_double=depth, double_y_emb=False,
            device=None, dtype=torch.float32, operations=comfy.ops.disable_weight_init,
        )  # fmt: skip

    sd = _random_tensors(_shapes(factory), seed, torch.float32)
    sd["control_type"] = torch.tensor(2.0)
    return _save(sd, path, torch.float16)


# ----------------------------------------------------------------------------------------------------------
# Flux and Z-Image: the width is fixed by ComfyUI's detection (hidden 3072 for Flux, dim 3840 for
# Z-Image), so a stand-in is one block at full width. The text context width comes from the file:
# 4096 (T5-XXL) and 2560 (Qwen3-4B) for files the real text encoders feed, smaller for tests whose
# text encoder is built small in memory (tests/comfy_test_nodes).

T5_WIDTH, QWEN3_4B_WIDTH = 4096, 2560


def _norm_scales_to_one(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    for name, t in sd.items():
        if name.endswith(".scale") and t.ndim == 1:  # RMSNorm gains (q/k norms): 0 would silence them
            t.fill_(1.0)
    return sd


def flux_config(context_dim: int = T5_WIDTH, in_channels: int = 16) -> dict:
    """FLUX.1 [dev] at one double block (ComfyUI fixes hidden 3072, 24 heads, axes [16, 56, 56])."""
    return {
        "image_model": "flux", "axes_dim": [16, 56, 56], "num_heads": 24, "mlp_ratio": 4.0, "theta": 10000,
        "out_channels": 16, "qkv_bias": True, "patch_size": 2, "in_channels": in_channels,
        "hidden_size": 3072, "context_in_dim": context_dim, "vec_in_dim": 768, "depth": 1,
        "depth_single_blocks": 0, "guidance_embed": True,
    }  # fmt: skip


def save_flux_dev(path: str | Path, context_dim: int = T5_WIDTH, seed: int = 0) -> Path:
    """A FLUX.1 [dev] diffusion model for UNETLoader (``supported_models.Flux``: guidance-distilled,
    CONST flow, 16-channel Flux latents), bf16: 404M parameters (0.8 GB) at the T5 width."""
    comfy_importable()
    import comfy.ldm.flux.model
    import comfy.ops

    config = flux_config(context_dim)
    shapes = _shapes(lambda: comfy.ldm.flux.model.Flux(**config, operations=comfy.ops.disable_weight_init))
    sd = _norm_scales_to_one(_random_tensors(shapes, seed, torch.float32))
    return _save(sd, path, torch.bfloat16)


def save_flux_depth_controlnet(path: str | Path, context_dim: int = T5_WIDTH, seed: int = 0) -> Path:
    """An XLabs-format Flux ControlNet (``flux-depth-controlnet-v3`` kind, one block, bf16, 382M
    parameters): ``controlnet_blocks.*`` beside Flux's own blocks and a pixel hint block, which
    ControlNetLoader detects without needing a VAE."""
    comfy_importable()
    import comfy.ldm.flux.controlnet
    import comfy.ops

    config = flux_config(context_dim)
    shapes = _shapes(
        lambda: comfy.ldm.flux.controlnet.ControlNetFlux(**config, operations=comfy.ops.disable_weight_init)
    )
    sd = _norm_scales_to_one(_random_tensors(shapes, seed, torch.float32, _controlnet_gain))
    return _save(sd, path, torch.bfloat16)


def save_flux_vae(path: str | Path, seed: int = 2) -> Path:
    """The 16-channel Flux autoencoder (``ae.safetensors`` kind, 83.8M parameters, fp16) for VAELoader."""
    return _save(kl_vae_state_dict(16, seed), path, torch.float16)


def zimage_config(context_dim: int = QWEN3_4B_WIDTH) -> dict:
    """Z-Image (Turbo) at one layer: ComfyUI's ZImage needs dim 3840 (30 heads, axes [32, 48, 48])."""
    return {
        "image_model": "lumina2", "patch_size": 2, "in_channels": 16, "dim": 3840,
        "cap_feat_dim": context_dim, "n_layers": 1, "qk_norm": True, "n_heads": 30, "n_kv_heads": 30,
        "axes_dims": [32, 48, 48], "axes_lens": [1536, 512, 512], "rope_theta": 256.0,
        "ffn_dim_multiplier": 8.0 / 3.0, "z_image_modulation": True, "time_scale": 1000.0,
        "pad_tokens_multiple": 32,
    }  # fmt: skip


def save_zimage(path: str | Path, context_dim: int = QWEN3_4B_WIDTH, seed: int = 0) -> Path:
    """A Z-Image diffusion model for UNETLoader (``supported_models.ZImage``: CONST flow with shift 3,
    Flux latents), bf16: one layer, 0.9B parameters (1.8 GB); a model of no layers ignores the text."""
    comfy_importable()
    import comfy.ldm.lumina.model
    import comfy.ops

    config = zimage_config(context_dim)
    shapes = _shapes(
        lambda: comfy.ldm.lumina.model.NextDiT(**config, operations=comfy.ops.disable_weight_init)
    )
    sd = _norm_scales_to_one(_random_tensors(shapes, seed, torch.float32))
    return _save(sd, path, torch.bfloat16)


# Small text encoders of the real classes, for tests: ComfyUI's loader nodes build T5-XXL (4.8B
# parameters) and Qwen3-4B (4.0B) at full size whatever the file holds, so a test server builds them
# small through comfy.sd.load_clip's model_options (tests/comfy_test_nodes: FlashTexTestTextEncoder).
T5_TINY = {"num_layers": 1, "d_model": 64, "d_ff": 128, "num_heads": 2, "d_kv": 32}
QWEN3_TINY = {
    "hidden_size": 64, "intermediate_size": 128, "num_hidden_layers": 3, "num_attention_heads": 2,
    "num_key_value_heads": 1,
}  # fmt: skip
TINY_TEXT_WIDTH = 64


def save_tiny_t5(path: str | Path, seed: int = 5) -> Path:
    """A T5 encoder of :data:`T5_TINY` (ComfyUI's T5 class), bf16, with the one key ComfyUI's T5-XXL
    detection reads (``encoder.block.23...wi_1``) as a 1-element dummy."""
    comfy_importable()
    import comfy.ops
    import comfy.text_encoders.t5

    config = {
        **json.loads((COMFY_DIR / "comfy" / "text_encoders" / "t5_config_xxl.json").read_text()),
        **T5_TINY,
    }
    shapes = _shapes(lambda: comfy.text_encoders.t5.T5(config, None, None, comfy.ops.disable_weight_init))
    sd = _random_tensors(shapes, seed, torch.float32)
    sd["encoder.block.23.layer.1.DenseReluDense.wi_1.weight"] = torch.zeros(1, 4096)
    return _save(sd, path, torch.bfloat16)


def save_tiny_qwen3(path: str | Path, seed: int = 7) -> Path:
    """A Qwen3 text encoder of :data:`QWEN3_TINY` (ComfyUI's Qwen3_4B class), bf16."""
    comfy_importable()
    import comfy.ops
    import comfy.text_encoders.llama as llama

    shapes = _shapes(lambda: llama.Qwen3_4B(QWEN3_TINY, None, None, comfy.ops.disable_weight_init))
    return _save(_random_tensors(shapes, seed, torch.float32), path, torch.bfloat16)


# ----------------------------------------------------------------------------------------------------------
# Qwen-Image: video-VAE latents (Wan 2.1, 5-D with one frame); widths fixed as Flux's are.

QWEN_IMAGE_CONTEXT = 3584  # Qwen2.5-VL-7B's width, fixed by ComfyUI's QwenImage (joint_attention_dim)


def qwen_image_state_dict(seed: int = 0) -> dict[str, torch.Tensor]:
    """Qwen-Image's transformer at one layer (``supported_models.QwenImage``: CONST flow, Wan21
    latents), fp32: 380M parameters (the width, 24 heads of 128, is fixed by ComfyUI's detection)."""
    comfy_importable()
    import comfy.ldm.qwen_image.model
    import comfy.ops

    def factory():
        return comfy.ldm.qwen_image.model.QwenImageTransformer2DModel(
            image_model="qwen_image", in_channels=64, num_layers=1, operations=comfy.ops.disable_weight_init
        )

    return _norm_scales_to_one(_random_tensors(_shapes(factory), seed, torch.float32))


def wan21_vae_state_dict(dim: int = 8, seed: int = 2) -> dict[str, torch.Tensor]:
    """A Wan 2.1 video VAE (Qwen-Image's) of base width ``dim`` (96 in the real file; ComfyUI reads it
    off ``decoder.head.0.gamma``, so 8 loads: 0.9M parameters), fp32: 16-channel 5-D latents."""
    comfy_importable()
    import comfy.ldm.wan.vae

    def factory():
        return comfy.ldm.wan.vae.WanVAE(
            dim=dim, z_dim=16, dim_mult=[1, 2, 4, 4], num_res_blocks=2, attn_scales=[],
            temperal_downsample=[False, True, True], dropout=0.0,
        )  # fmt: skip

    sd = _random_tensors(_shapes(factory), seed, torch.float32)
    for name, t in sd.items():
        if name.endswith(".gamma"):  # RMS norm gains
            t.fill_(1.0)
    return sd
