"""Random-weight Stable Diffusion 1.5 family models for tests and benchmarks (no downloads, no diffusers).

Everything is built with ComfyUI's own classes (``.venv/comfyui``) and random weights, so the objects are
what ComfyUI's loaders make from a real file of that layout:

* tiny SD1.5 UNet (25.8M params, 52 MB fp16): :func:`tiny_unet_state_dict`, :func:`save_tiny_unet`,
  :func:`tiny_unet_patcher`; ComfyUI detects it as ``comfy.supported_models.SD15``.
* tiny ControlNet of the same architecture (15.3M params, 31 MB fp16): :func:`tiny_controlnet`,
  :func:`save_tiny_controlnet`, :func:`tiny_controlnet_state_dict`.
* full-size SD1.5 ControlNet in the diffusers layout (the layout LightControlNet is published in,
  361.3M params, 0.72 GB fp16): :func:`save_diffusers_controlnet`, :func:`diffusers_controlnet_state_dict`.
* TAESD for SD1.5 latents (2.4M params): :func:`taesd_state_dict`, :func:`save_taesd`, :func:`taesd_vae`,
  :func:`save_taesd_vae_approx`.
* full-size SD1.5 UNet (859.5M params) and ControlNet in memory, fp32, for CPU benchmarks:
  :func:`full_sd15_unet_patcher`, :func:`full_sd15_controlnet`.
* :func:`predict_eps`: one noise prediction through ComfyUI's sampling path (``CFGGuider``), optionally
  with a ControlNet and hint, as a KSampler step computes it.
* :func:`populate_models_dir` writes the small files where ComfyUI's loader nodes look;
  :func:`comfy_nodes` imports ComfyUI's ``nodes.py`` in-process.

Where ComfyUI's loaders look (inside its ``models`` folder):

* ``UNETLoader`` ("Load Diffusion Model"): ``diffusion_models/<name>.safetensors`` (``unet/`` is the
  legacy folder, also searched); it calls ``comfy.sd.load_diffusion_model``.
* ``ControlNetLoader``: ``controlnet/<name>.safetensors`` (``t2i_adapter/`` is also searched); it calls
  ``comfy.controlnet.load_controlnet``, which takes ldm (``zero_convs.*``) and diffusers
  (``controlnet_cond_embedding.*``) key layouts.
* ``VAELoader``: a plain file in ``vae/`` holding ``taesd_encoder.*``, ``taesd_decoder.*``, ``vae_scale``,
  ``vae_shift`` (:func:`save_taesd`), listed by file name; or the choice ``"taesd"``, listed only when both
  ``vae_approx/taesd_encoder.<ext>`` and ``vae_approx/taesd_decoder.<ext>`` exist, with un-prefixed keys
  (:func:`save_taesd_vae_approx`); the loader adds the prefixes and ``vae_scale`` 0.18215, ``vae_shift`` 0.

Initialisation: linear/conv weights are ``N(0, (gain / sqrt(fan_in))^2)``, biases 0, norm weights 1, so
activations stay O(1) and outputs are finite (ComfyUI's layers skip their own init: ``torch.empty`` would
give garbage or NaN). The layers real models zero-initialise (ControlNet ``zero_convs``/``middle_block_out``,
the hint block's last conv, UNet ``out.2``) get random weights too, so a ControlNet really changes the
UNet's prediction, and depends on its hint. Values are copied, from a random offset per tensor, out of one
seeded pool of at most 2^24 standard normals: the CPU RNG costs ~10 ns per value, a scaled copy far less,
so 859.5M values take ~0.4 s to fill instead of ~9 s (first-touching fresh memory costs more than that).
The same seed gives the same weights.

Times below were measured on the 2-core CPU machine, first when it was otherwise idle, then (in brackets)
while another ComfyUI test run kept both cores busy.

Importing this module imports torch but not ComfyUI; every builder calls :func:`comfy_importable`, which
puts ``.venv/comfyui`` on ``sys.path`` and, without CUDA, switches ComfyUI to CPU mode (``--cpu``) before
``comfy.model_management`` is first imported.
"""

from __future__ import annotations

import math
import os
import re
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    import comfy.controlnet
    import comfy.model_patcher
    import comfy.sd

# ComfyUI's source: scripts/setup.sh's copy, or another (FLASHTEX_COMFYUI, e.g. scripts/gpu_bundle.sh's).
COMFY_DIR = Path(
    os.environ.get("FLASHTEX_COMFYUI") or Path(__file__).resolve().parents[1] / ".venv" / "comfyui"
)

# SD1.5 UNet (ldm / "openaimodel" layout) as ComfyUI's detection describes it; SD15 adds num_heads=8.
SD15_UNET_CONFIG: dict = {
    "use_checkpoint": False,
    "image_size": 32,
    "out_channels": 4,
    "use_spatial_transformer": True,
    "legacy": False,
    "adm_in_channels": None,
    "in_channels": 4,
    "model_channels": 320,
    "num_res_blocks": [2, 2, 2, 2],
    "transformer_depth": [1, 1, 1, 1, 1, 1, 0, 0],
    "transformer_depth_output": [1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0],
    "channel_mult": [1, 2, 4, 4],
    "transformer_depth_middle": 1,
    "use_linear_in_transformer": False,
    "context_dim": 768,
    "use_temporal_attention": False,
    "use_temporal_resblock": False,
}

# The smallest UNet ComfyUI still detects as SD15 (model_channels 320, context 768, conv proj_in):
# one level without down/up-sampling, one ResBlock + one transformer block per stage.
TINY_UNET_CONFIG: dict = {
    **SD15_UNET_CONFIG,
    "num_res_blocks": [1],
    "transformer_depth": [1],
    "transformer_depth_output": [1, 1],
    "channel_mult": [1],
    "transformer_depth_middle": 1,
}

SD15_HEADS = {"num_heads": 8, "num_head_channels": -1}
HINT_CHANNELS = 3
SD15_VAE_SCALE = 0.18215  # what VAELoader sets for "taesd"
LATENT_CHANNELS = 4
CONTEXT_DIM = 768
_POOL_MAX = 1 << 24  # larger than SD1.5's largest tensor (1280*1280*3*3 = 14.7M values)


def comfy_importable() -> Path:
    """Put ``.venv/comfyui`` on ``sys.path`` so ``import comfy.*`` works in-process; return that folder.

    It is appended, not prepended: ComfyUI's top-level ``nodes.py`` must not shadow this repository's
    ``nodes`` package (use :func:`comfy_nodes` for ComfyUI's). Without CUDA, ComfyUI is switched to CPU
    mode (its ``--cpu`` flag) before ``comfy.model_management`` is imported, which otherwise fails looking
    for a GPU; once imported, its device choice is fixed for the process.
    """
    if not (COMFY_DIR / "comfy").is_dir():
        raise RuntimeError(f"no ComfyUI at {COMFY_DIR}; run scripts/setup.sh first")
    path = str(COMFY_DIR)
    if path not in sys.path:
        sys.path.append(path)
    if "comfy.model_management" not in sys.modules and not torch.cuda.is_available():
        import comfy.cli_args

        comfy.cli_args.args.cpu = True
    return COMFY_DIR


# ----------------------------------------------------------------------------------------------------------
# random init


class _Filler:
    """Fills tensors with seeded N(0, std^2) values copied from one pool of standard normals."""

    def __init__(self, seed: int, total_values: int) -> None:
        self._gen = torch.Generator().manual_seed(int(seed))
        self._n = max(1, min(_POOL_MAX, int(total_values)))
        pool = torch.randn(self._n, generator=self._gen)
        self._pool = torch.cat([pool, pool])  # any offset + length <= n is one contiguous slice

    def normal_(self, t: torch.Tensor, std: float) -> None:
        flat = t.view(-1)
        pos, total = 0, flat.numel()
        while pos < total:
            k = min(self._n, total - pos)
            off = int(torch.randint(self._n, (1,), generator=self._gen))
            dst, src, scale = flat[pos : pos + k], self._pool[off : off + k], (-std if off % 2 else std)
            if dst.dtype == src.dtype:
                torch.mul(src, scale, out=dst)  # one pass
            else:
                dst.copy_(src)  # casting copy, then scale in place: faster than a casting mul
                dst.mul_(scale)
            pos += k


GainFn = Callable[[str, torch.Size], float]


def _unit_gain(name: str, shape: torch.Size) -> float:
    return 1.0


def _fill_(filler: _Filler, name: str, t: torch.Tensor, gain: GainFn) -> None:
    if t.ndim >= 2:  # linear (out, in) and conv (out, in, kh, kw) weights
        fan_in = math.prod(t.shape[1:])
        filler.normal_(t, gain(name, t.shape) / math.sqrt(fan_in))
    elif name.endswith("bias"):
        t.zero_()
    elif t.ndim == 1 and name.endswith("weight"):  # GroupNorm / LayerNorm scale
        t.fill_(1.0)
    else:
        t.zero_()


def _random_tensors(
    named_shapes: Iterable[tuple[str, torch.Size]], seed: int, dtype: torch.dtype, gain: GainFn = _unit_gain
) -> dict[str, torch.Tensor]:
    named_shapes = list(named_shapes)
    filler = _Filler(seed, sum(math.prod(s) for _, s in named_shapes))
    out: dict[str, torch.Tensor] = {}
    for name, shape in named_shapes:
        t = torch.empty(shape, dtype=dtype)
        _fill_(filler, name, t, gain)
        out[name] = t
    return out


@torch.no_grad()
def _randomize_module_(module: torch.nn.Module, seed: int, gain: GainFn = _unit_gain) -> None:
    """Same values as ``_random_tensors`` over ``module.state_dict()``, written in place."""
    items = list(module.state_dict(keep_vars=True).items())
    filler = _Filler(seed, sum(t.numel() for _, t in items))
    for name, t in items:
        _fill_(filler, name, t.data, gain)


def _shapes(factory: Callable[[], torch.nn.Module]) -> list[tuple[str, torch.Size]]:
    """Names and shapes of a module's state dict, built on the meta device (no memory, no time)."""
    with torch.device("meta"):
        module = factory()
    return [(k, v.shape) for k, v in module.state_dict().items()]


def _save(sd: dict[str, torch.Tensor], path: str | Path, dtype: torch.dtype | None) -> Path:
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if dtype is not None:
        sd = {k: v.to(dtype) for k, v in sd.items()}
    save_file({k: v.contiguous() for k, v in sd.items()}, str(path))
    return path


# ----------------------------------------------------------------------------------------------------------
# UNet


def _unet_module(config: dict, dtype: torch.dtype, device: str | torch.device | None = None):
    comfy_importable()
    import comfy.ldm.modules.diffusionmodules.openaimodel as openaimodel
    import comfy.ops

    return openaimodel.UNetModel(
        **config, **SD15_HEADS, dtype=dtype, device=device, operations=comfy.ops.disable_weight_init
    )


def unet_state_dict(
    config: dict, seed: int = 0, dtype: torch.dtype = torch.float32
) -> dict[str, torch.Tensor]:
    """Random ldm-layout (``input_blocks.*``, ``middle_block.*``, ``output_blocks.*``, ``out.*``) UNet weights
    for ``config`` (a ComfyUI unet_config such as :data:`SD15_UNET_CONFIG`), no key prefix."""
    return _random_tensors(_shapes(lambda: _unet_module(config, dtype)), seed, dtype)


def tiny_unet_state_dict(seed: int = 0) -> dict[str, torch.Tensor]:
    """Random weights (fp32) of the tiny SD1.5-layout UNet :data:`TINY_UNET_CONFIG`.

    model_channels 320, channel_mult [1], num_res_blocks 1, one transformer block (8 heads, context 768,
    conv proj_in) in the input, middle and both output stages, so every kind of SD1.5 block and ControlNet
    injection point is there: 25.8M parameters, 168 tensors, 52 MB as fp16. ``comfy.sd.load_diffusion_model``
    detects it as ``comfy.supported_models.SD15``; latents need no size multiple (no down-sampling).
    """
    return unet_state_dict(TINY_UNET_CONFIG, seed)


def save_tiny_unet(path: str | Path, seed: int = 0) -> Path:
    """Write :func:`tiny_unet_state_dict` as fp16 safetensors (52 MB, 0.3 s [1.6 s]) for ``UNETLoader``
    (``models/diffusion_models/``); returns the path."""
    return _save(tiny_unet_state_dict(seed), path, torch.float16)


def _unet_patcher(
    config: dict, seed: int, dtype: torch.dtype, device: str | torch.device | None
) -> comfy.model_patcher.ModelPatcher:
    comfy_importable()
    import comfy.model_management
    import comfy.model_patcher
    import comfy.supported_models

    model_config = comfy.supported_models.SD15(dict(config))
    model_config.set_inference_dtype(dtype, None)
    offload_device = comfy.model_management.unet_offload_device()
    model = model_config.get_model({}, device=offload_device)
    _randomize_module_(model.diffusion_model, seed)
    load_device = comfy.model_management.get_torch_device() if device is None else torch.device(device)
    return comfy.model_patcher.ModelPatcher(model, load_device=load_device, offload_device=offload_device)


def tiny_unet_patcher(
    seed: int = 0, dtype: torch.dtype = torch.float32, device: str | torch.device | None = None
) -> comfy.model_patcher.ModelPatcher:
    """The tiny SD15 UNet of :func:`tiny_unet_state_dict` (same weights for the same seed) as an in-memory
    ``ModelPatcher`` around ``comfy.model_base.BaseModel`` (SD15 config, EPS), weights in ``dtype`` on the
    offload device; ``device`` is the load device (default: ComfyUI's torch device). 0.3 s [0.8 s]."""
    return _unet_patcher(TINY_UNET_CONFIG, seed, dtype, device)


def full_sd15_unet_patcher(
    seed: int = 0, dtype: torch.dtype = torch.float32, device: str | torch.device | None = None
) -> comfy.model_patcher.ModelPatcher:
    """Full-size SD1.5 UNet (859.5M parameters, 3.4 GB in fp32) with random weights as a ``ModelPatcher``,
    for CPU benchmarks at 512x512 (64x64 latents). Building takes 1.8-5 s [9 s], nearly all of it
    page-faulting 3.4 GB of fresh memory; one 512x512 noise prediction then takes 10-15 s [26-29 s]."""
    return _unet_patcher(SD15_UNET_CONFIG, seed, dtype, device)


# ----------------------------------------------------------------------------------------------------------
# ControlNet


_SILU_GAIN = 1.7  # ~1 / rms(silu(z)) for z ~ N(0, 1): keeps the 8-conv hint block's output O(1)
_HINT_OUT = 14  # index of the hint block's last conv (3->16->16->32->32->96->96->256->320, SiLU between)


def _controlnet_gain(name: str, shape: torch.Size) -> float:
    if name.startswith("input_hint_block.") and not name.startswith(f"input_hint_block.{_HINT_OUT}."):
        return _SILU_GAIN  # hint convs followed by SiLU; with gain 1 the hint would fade to ~0.01
    return 1.0


def _controlnet_module(config: dict, dtype: torch.dtype, device: str | torch.device | None = None):
    comfy_importable()
    import comfy.cldm.cldm
    import comfy.ops

    cfg = {k: v for k, v in config.items() if k != "out_channels"}
    return comfy.cldm.cldm.ControlNet(
        **cfg,
        **SD15_HEADS,
        hint_channels=HINT_CHANNELS,
        dtype=dtype,
        device=device,
        operations=comfy.ops.disable_weight_init,
    )


def controlnet_state_dict(
    config: dict, seed: int = 0, dtype: torch.dtype = torch.float32
) -> dict[str, torch.Tensor]:
    """Random ldm-layout ControlNet weights (``input_hint_block.*``, ``input_blocks.*``, ``zero_convs.*``,
    ``middle_block.*``, ``middle_block_out.*``, no prefix) for the UNet ``config``; 3 hint channels.
    The zero convolutions get random (non-zero) weights."""
    return _random_tensors(_shapes(lambda: _controlnet_module(config, dtype)), seed, dtype, _controlnet_gain)


def tiny_controlnet_state_dict(seed: int = 0) -> dict[str, torch.Tensor]:
    """ldm-layout weights (fp32) of a ControlNet matching the tiny UNet: 15.3M parameters, 110 tensors.
    Its residuals (2 ``zero_convs`` outputs and ``middle_block_out``, 320 channels at latent size) line up
    with the tiny UNet's two skip connections and middle block."""
    return controlnet_state_dict(TINY_UNET_CONFIG, seed)


def tiny_controlnet(seed: int = 0) -> comfy.controlnet.ControlNet:
    """:func:`tiny_controlnet_state_dict` loaded through ``comfy.controlnet.load_controlnet_state_dict``
    (what ``ControlNetLoader`` does with a file): a ``comfy.controlnet.ControlNet``. 0.3 s [0.9 s]."""
    comfy_importable()
    import comfy.controlnet

    control = comfy.controlnet.load_controlnet_state_dict(tiny_controlnet_state_dict(seed))
    assert isinstance(control, comfy.controlnet.ControlNet), control
    return control


def save_tiny_controlnet(path: str | Path, seed: int = 0) -> Path:
    """Write :func:`tiny_controlnet_state_dict` as fp16 safetensors (31 MB) for ``ControlNetLoader``
    (``models/controlnet/``); returns the path."""
    return _save(tiny_controlnet_state_dict(seed), path, torch.float16)


def full_sd15_controlnet(
    seed: int = 0, dtype: torch.dtype = torch.float32, device: str | torch.device | None = None
) -> comfy.controlnet.ControlNet:
    """Full-size SD1.5 ControlNet (361.3M parameters, 1.45 GB fp32), random weights, in memory.

    Built directly as ``comfy.cldm.cldm.ControlNet`` and wrapped in ``comfy.controlnet.ControlNet`` the way
    ``load_controlnet_state_dict`` ends (no second copy of the weights); ``device`` is the load device.
    0.7-0.8 s [4 s].
    """
    comfy_importable()
    import comfy.controlnet
    import comfy.model_management

    model = _controlnet_module(SD15_UNET_CONFIG, dtype, device=comfy.model_management.unet_offload_device())
    _randomize_module_(model, seed, _controlnet_gain)
    load_device = comfy.model_management.get_torch_device() if device is None else torch.device(device)
    return comfy.controlnet.ControlNet(model, load_device=load_device, manual_cast_dtype=None)


def diffusers_controlnet_key_map(ldm_keys: Iterable[str], config: dict | None = None) -> dict[str, str]:
    """ldm ControlNet key -> diffusers key, the inverse of the renaming ``load_controlnet_state_dict`` applies
    to diffusers ControlNets (``comfy.utils.unet_to_diffusers`` plus ``controlnet_cond_embedding.*``,
    ``controlnet_down_blocks.*`` and ``controlnet_mid_block.*``). Raises if a key has no diffusers name."""
    comfy_importable()
    import comfy.utils

    ldm_keys = list(ldm_keys)
    inverse: dict[str, str] = {}
    for diffusers_key, ldm_key in comfy.utils.unet_to_diffusers(config or SD15_UNET_CONFIG).items():
        if diffusers_key.startswith(("class_embedding.", "add_embedding.")):
            continue
        assert ldm_key not in inverse, f"two diffusers names for {ldm_key}"
        inverse[ldm_key] = diffusers_key

    hint_convs = sorted(
        {int(m.group(1)) for k in ldm_keys if (m := re.match(r"input_hint_block\.(\d+)\.weight$", k))}
    )
    hint_names = {i: f"blocks.{n - 1}" for n, i in enumerate(hint_convs)}
    hint_names[hint_convs[0]] = "conv_in"
    hint_names[hint_convs[-1]] = "conv_out"

    out: dict[str, str] = {}
    for k in ldm_keys:
        if k in inverse:
            out[k] = inverse[k]
        elif m := re.match(r"zero_convs\.(\d+)\.0\.(weight|bias)$", k):
            out[k] = f"controlnet_down_blocks.{m.group(1)}.{m.group(2)}"
        elif m := re.match(r"middle_block_out\.0\.(weight|bias)$", k):
            out[k] = f"controlnet_mid_block.{m.group(1)}"
        elif m := re.match(r"input_hint_block\.(\d+)\.(weight|bias)$", k):
            out[k] = f"controlnet_cond_embedding.{hint_names[int(m.group(1))]}.{m.group(2)}"
        else:
            raise KeyError(f"no diffusers name for ControlNet key {k}")
    return out


def diffusers_controlnet_state_dict(
    seed: int = 0, dtype: torch.dtype = torch.float16
) -> dict[str, torch.Tensor]:
    """Full-size SD1.5 ControlNet (361.3M parameters, 340 tensors) with random weights, keys in the diffusers
    layout (``controlnet_cond_embedding.conv_in.weight``, ``down_blocks.0.resnets.0.conv1.weight``,
    ``controlnet_down_blocks.0.weight``, ``controlnet_mid_block.weight``, ...). The values equal
    ``controlnet_state_dict(SD15_UNET_CONFIG, seed)`` renamed by :func:`diffusers_controlnet_key_map`."""
    ldm = controlnet_state_dict(SD15_UNET_CONFIG, seed, dtype)
    names = diffusers_controlnet_key_map(ldm.keys())
    return {names[k]: v for k, v in ldm.items()}


def save_diffusers_controlnet(path: str | Path, seed: int = 0, dtype: torch.dtype = torch.float16) -> Path:
    """Write :func:`diffusers_controlnet_state_dict` as safetensors (0.72 GB in fp16): the architecture and
    key layout of LightControlNet / ``diffusers.ControlNetModel`` for SD1.5 (model_channels 320, channel_mult
    [1,2,4,4], 2 res blocks, attention at levels 0-2, context 768, 8 heads, 3 hint channels), which
    ``comfy.controlnet.load_controlnet`` recognises by matching its fixed SD15 diffusers config.

    Build 0.5 s [2-4 s], save 0.3 s [0.4 s] (into the page cache); ``load_controlnet`` then takes 0.4 s
    [0.6-2.5 s]. Returns the path.
    """
    return _save(diffusers_controlnet_state_dict(seed, dtype), path, None)


# ----------------------------------------------------------------------------------------------------------
# TAESD


def _taesd_gain(name: str, shape: torch.Size) -> float:
    if shape[0] <= LATENT_CHANNELS:  # encoder conv(64, 4) / decoder conv(64, 3): linear outputs
        return 1.0
    if name.endswith(".conv.4.weight"):  # last conv of a residual Block: keep the residual stream O(1)
        return 0.5
    return math.sqrt(2.0)  # followed by ReLU


def taesd_state_dict(seed: int = 0) -> dict[str, torch.Tensor]:
    """Random TAESD (``comfy.taesd.taesd.TAESD``, 4 latent channels) weights, fp32: ``taesd_encoder.*``
    (1.22M params) and ``taesd_decoder.*`` (1.22M) plus ``vae_scale`` = 0.18215 and ``vae_shift`` = 0, the
    values ``VAELoader`` sets for SD1.5's "taesd". ``comfy.sd.VAE(sd=...)`` turns it into a TAESD VAE.
    Kaiming-normal convs (gain sqrt(2), 0.5 for each Block's last conv), zero biases."""
    comfy_importable()
    import comfy.taesd.taesd

    sd = _random_tensors(
        _shapes(lambda: comfy.taesd.taesd.TAESD(latent_channels=LATENT_CHANNELS)),
        seed,
        torch.float32,
        _taesd_gain,
    )
    sd["vae_scale"] = torch.tensor(SD15_VAE_SCALE)
    sd["vae_shift"] = torch.tensor(0.0)
    return sd


def save_taesd(path: str | Path, seed: int = 0) -> Path:
    """Write :func:`taesd_state_dict` as one fp32 safetensors file (9.8 MB) for ``VAELoader`` from
    ``models/vae/``; returns the path."""
    return _save(taesd_state_dict(seed), path, None)


def taesd_vae(seed: int = 0) -> comfy.sd.VAE:
    """:func:`taesd_state_dict` as an in-memory ``comfy.sd.VAE`` (what ``VAELoader`` returns). Encodes
    (B, H, W, 3) images in [0, 1] to (B, 4, H/8, W/8) latents."""
    comfy_importable()
    import comfy.sd

    vae = comfy.sd.VAE(sd=taesd_state_dict(seed))
    vae.throw_exception_if_invalid()
    return vae


def save_taesd_vae_approx(folder: str | Path, seed: int = 0) -> tuple[Path, Path]:
    """Write ``taesd_encoder.safetensors`` and ``taesd_decoder.safetensors`` (un-prefixed keys, fp32,
    4.9 MB each) into ``folder``, which should be ComfyUI's ``models/vae_approx``; ``VAELoader`` then lists
    ``"taesd"`` and loads them with ``vae_scale`` 0.18215 (same weights as :func:`taesd_state_dict`)."""
    sd = taesd_state_dict(seed)
    folder = Path(folder)
    paths = []
    for part in ("encoder", "decoder"):
        prefix = f"taesd_{part}."
        part_sd = {k[len(prefix) :]: v for k, v in sd.items() if k.startswith(prefix)}
        paths.append(_save(part_sd, folder / f"taesd_{part}.safetensors", None))
    return paths[0], paths[1]


# ----------------------------------------------------------------------------------------------------------
# one prediction through ComfyUI's sampler path


def random_context(batch: int = 1, tokens: int = 77, seed: int = 0) -> torch.Tensor:
    """A stand-in for CLIP-L text embeddings: (batch, tokens, 768) standard normals."""
    g = torch.Generator().manual_seed(seed)
    return torch.randn(batch, tokens, CONTEXT_DIM, generator=g)


def predict_eps(
    model: comfy.model_patcher.ModelPatcher,
    x_noisy: torch.Tensor,
    sigma: float,
    context: torch.Tensor,
    control: comfy.controlnet.ControlBase | None = None,
    hint: torch.Tensor | None = None,
    strength: float = 1.0,
    negative_context: torch.Tensor | None = None,
    cfg: float = 1.0,
) -> torch.Tensor:
    """The model's noise prediction eps(x_noisy, sigma) as one KSampler step computes it, on CPU in fp32.

    Runs ``comfy.samplers.CFGGuider`` with a ``KSAMPLER`` whose sampler function makes a single model call
    at ``x_noisy`` (in the sampler's space: scaled latents plus ``sigma`` * noise), so ComfyUI does what it
    does when sampling: loads the models, runs ``ControlNet.pre_run``/``get_control``, scales the input by
    1/sqrt(1 + sigma^2) and turns the EPS output into a denoised x0. Returns (x_noisy - x0) / sigma.

    ``control`` and ``hint`` ((B, H, W, 3) image in [0, 1], 8x the latent size, as the ControlNet apply
    nodes take it; other sizes are resized) attach a ControlNet as ``ControlNetApplyAdvanced`` does.
    ``cfg`` != 1 also evaluates ``negative_context`` (default: zeros) and applies classifier-free guidance.
    """
    comfy_importable()
    import comfy.samplers

    cond_opts: dict = {}
    if control is not None:  # as ControlNetApplyAdvanced: one copy, on positive and negative
        if hint is None:
            raise ValueError("a ControlNet needs a hint image")
        cond_opts["control"] = control.copy().set_cond_hint(hint.movedim(-1, 1), strength, (0.0, 1.0))
        cond_opts["control_apply_to_uncond"] = False
    if negative_context is None:
        negative_context = torch.zeros_like(context)
    guider = comfy.samplers.CFGGuider(model)
    guider.set_conds([[context, dict(cond_opts)]], [[negative_context, dict(cond_opts)]])
    guider.set_cfg(cfg)

    captured: dict[str, torch.Tensor] = {}

    def one_call(model_k, x, sigmas, extra_args=None, callback=None, disable=None):
        xn = x_noisy.to(device=x.device, dtype=x.dtype)
        captured["x0"] = model_k(xn, sigmas[0] * xn.new_ones([xn.shape[0]]), **(extra_args or {}))
        return x

    sigmas = torch.tensor([float(sigma), 0.0])
    zeros = torch.zeros_like(x_noisy, dtype=torch.float32)
    with torch.no_grad():
        guider.sample(zeros, zeros, comfy.samplers.KSAMPLER(one_call), sigmas, disable_pbar=True, seed=0)
    x0 = captured["x0"].float().cpu()
    return (x_noisy.float().cpu() - x0) / float(sigma)


# ----------------------------------------------------------------------------------------------------------
# ComfyUI's loader nodes and a models folder they find

TINY_UNET_FILE = "tiny_sd15_unet.safetensors"  # models/diffusion_models/
TINY_CONTROLNET_FILE = "tiny_sd15_controlnet.safetensors"  # models/controlnet/
DIFFUSERS_CONTROLNET_FILE = "random_sd15_controlnet_diffusers.safetensors"  # models/controlnet/
TAESD_FILE = "random_taesd_sd15.safetensors"  # models/vae/


def comfy_nodes():
    """ComfyUI's ``nodes.py`` (``UNETLoader``, ``ControlNetLoader``, ``VAELoader``, ...) imported in-process
    as module ``comfyui_nodes``, since ``nodes`` is this pack's own package. ~1.2 s the first time."""
    import importlib.util

    comfy_importable()
    if "comfyui_nodes" not in sys.modules:
        spec = importlib.util.spec_from_file_location("comfyui_nodes", COMFY_DIR / "nodes.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["comfyui_nodes"] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules["comfyui_nodes"]
            raise
    return sys.modules["comfyui_nodes"]


def populate_models_dir(
    models_dir: str | Path, seed: int = 0, diffusers_controlnet: bool = False
) -> dict[str, Path]:
    """Write the random models where ComfyUI's loaders look, under ``models_dir`` (a ComfyUI ``models``
    folder, e.g. a test server's ``<base>/models``), and return their paths by role:

    * ``"unet"``: ``diffusion_models/tiny_sd15_unet.safetensors`` (UNETLoader),
    * ``"controlnet"``: ``controlnet/tiny_sd15_controlnet.safetensors`` (ControlNetLoader),
    * ``"vae"``: ``vae/random_taesd_sd15.safetensors`` (VAELoader, listed under its file name),
    * ``"taesd_encoder"``/``"taesd_decoder"``: ``vae_approx/taesd_{encoder,decoder}.safetensors``
      (VAELoader choice ``"taesd"``),
    * ``"diffusers_controlnet"`` if asked: ``controlnet/random_sd15_controlnet_diffusers.safetensors``
      (full size, 0.72 GB, 1-4 s).

    ~100 MB and ~1 s [3 s] without the diffusers ControlNet.
    """
    models = Path(models_dir)
    out = {
        "unet": save_tiny_unet(models / "diffusion_models" / TINY_UNET_FILE, seed),
        "controlnet": save_tiny_controlnet(models / "controlnet" / TINY_CONTROLNET_FILE, seed),
        "vae": save_taesd(models / "vae" / TAESD_FILE, seed),
    }
    out["taesd_encoder"], out["taesd_decoder"] = save_taesd_vae_approx(models / "vae_approx", seed)
    if diffusers_controlnet:
        out["diffusers_controlnet"] = save_diffusers_controlnet(
            models / "controlnet" / DIFFUSERS_CONTROLNET_FILE, seed
        )
    return out


# ----------------------------------------------------------------------------------------------------------
# CLIP-L text encoder (there is no small CLIP: ComfyUI's SD1.5 tokenizer ships with it, the weights not)


def clip_text_state_dict(config_file: str, seed: int = 0, dtype: torch.dtype = torch.float32) -> dict:
    """A random-weight CLIP text encoder of the configuration ComfyUI ships as ``comfy/<config_file>``
    (Hugging Face keys ``text_model.*``, ``text_projection.weight``), embeddings at std 0.02."""
    comfy_importable()
    import json

    import comfy.clip_model

    config = json.loads((COMFY_DIR / "comfy" / config_file).read_text())
    shapes = _shapes(lambda: comfy.clip_model.CLIPTextModel(config, torch.float32, "meta", torch.nn))
    sd = _random_tensors(shapes, seed, dtype)
    # Position ids are an index buffer in some layouts; embeddings must not be scaled like weights.
    for name, t in sd.items():
        if name.endswith("embedding.weight"):
            t.mul_(0.02 * math.sqrt(t.shape[1]))
    return sd


def clip_l_state_dict(seed: int = 0) -> dict[str, torch.Tensor]:
    """A random-weight CLIP ViT-L/14 text encoder (123M params) with the keys of a standalone
    SD1.5 text-encoder file (``text_model.*``, ``text_projection.weight``), fp32."""
    return clip_text_state_dict("sd1_clip_config.json", seed)


def save_random_clip_l(path: str | Path, seed: int = 0) -> Path:
    """Write :func:`clip_l_state_dict` as fp16 safetensors (~246 MB) for CLIPLoader
    (``models/text_encoders``, type ``stable_diffusion``)."""
    return _save(clip_l_state_dict(seed), path, torch.float16)


def save_tiny_checkpoint(path: str | Path, seed: int = 0) -> Path:
    """A single-file SD1.5 checkpoint for CheckpointLoaderSimple (fp16, ~300 MB): the tiny UNet
    (``model.diffusion_model.*``), the random CLIP-L (``cond_stage_model.transformer.*``) and
    TAESD as its VAE (``first_stage_model.taesd_*``, which ComfyUI loads as a TAESD VAE)."""
    sd = {f"model.diffusion_model.{k}": v for k, v in tiny_unet_state_dict(seed).items()}
    clip = {k: v for k, v in clip_l_state_dict(seed).items() if k.startswith("text_model.")}
    sd.update({f"cond_stage_model.transformer.{k}": v for k, v in clip.items()})
    sd.update({f"first_stage_model.{k}": v for k, v in taesd_state_dict(seed).items()})
    return _save(sd, path, torch.float16)


def save_tiny_controlnet_pth(path: str | Path, seed: int = 0) -> Path:
    """:func:`tiny_controlnet_state_dict` as a single-file ``.pth`` (torch.save, ldm layout, fp16),
    the format of ControlNet 1.1 releases such as ``control_v11f1p_sd15_depth.pth``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({k: v.half() for k, v in tiny_controlnet_state_dict(seed).items()}, path)
    return path


def sd_vae_state_dict(seed: int = 0) -> dict[str, torch.Tensor]:
    """Random weights of the SD1.5 VAE (AutoencoderKL, 83.7M parameters, ldm keys), fp32: what a
    checkpoint's ``first_stage_model.*`` holds, for comparing encoders."""
    comfy_importable()
    from comfy.ldm.models.autoencoder import AutoencoderKL

    ddconfig = {
        "double_z": True, "z_channels": 4, "resolution": 256, "in_channels": 3, "out_ch": 3, "ch": 128,
        "ch_mult": [1, 2, 4, 4], "num_res_blocks": 2, "attn_resolutions": [], "dropout": 0.0,
    }  # fmt: skip
    return _random_tensors(
        _shapes(lambda: AutoencoderKL(ddconfig=ddconfig, embed_dim=4)), seed, torch.float32
    )


def sd_vae(seed: int = 0) -> comfy.sd.VAE:
    """:func:`sd_vae_state_dict` as an in-memory ``comfy.sd.VAE``."""
    comfy_importable()
    import comfy.sd

    return comfy.sd.VAE(sd=sd_vae_state_dict(seed))
