"""Benchmark: one SDS iteration on full-size random-weight models of each family, on the CPU.

For each family the diffusion model is built at its real size from ComfyUI's own classes (the
configuration ComfyUI detects from the real file) with random weights, in memory; the encoder is
the family's TAESD (random); the conditioning is random tensors of the real shapes (no text
encoder: it runs once per prompt, not per step). One SDS iteration goes through the pack's guidance
adapter as in a run (CFG 50, or 1 with the embedded guidance of a distilled model), split into
diffusion / encoder / the pack's own work as bench/bench_sds.py does for SD1.5; medians over
``--steps`` after a warm-up step, and the process's peak RSS.

    .venv/bin/python bench/bench_sds_families.py sdxl [--resolution 256] [--batch 4] [--steps 2]
    .venv/bin/python bench/bench_sds_families.py --list

Families whose weights do not fit this machine's memory at the dtype given are refused with their
size (FLUX.1 is 11.9B parameters, SD3.5 Large 8.1B, Z-Image 6.2B).
"""

from __future__ import annotations

import argparse
import math
import resource
import statistics
import sys
import time
from pathlib import Path

import psutil
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import comfy_inproc  # noqa: E402
import family_test_models as fam  # noqa: E402
import sd_test_models  # noqa: E402
from bench_sds import Timed, sds_iterations  # noqa: E402

from flashtex.light.builtin import studio_environment  # noqa: E402
from flashtex.light.prefiltered import EnvironmentLight  # noqa: E402
from flashtex.mesh.vase import vase_mesh  # noqa: E402
from flashtex.render.gbuffer import RenderMesh  # noqa: E402
from flashtex.stage2.sds import SDSConfig, SDSTerm  # noqa: E402
from flashtex.texture.hashgrid import HashGridField  # noqa: E402

SDXL_FULL = {
    **fam.SDXL_UNET_CONFIG, "channel_mult": [1, 2, 4], "transformer_depth_middle": 10,
    "transformer_depth_output": [0, 0, 0, 2, 2, 2, 10, 10, 10],
}  # fmt: skip


def _mmdit(depth: int, pos_max: int, x_self_attn: list[int]) -> dict:
    return {**fam.mmdit_config(depth, pos_max), "x_block_self_attn_layers": x_self_attn}


# family -> (ComfyUI config class, unet_config, text context (tokens, width), pooled width or None,
#            extra conditioning, CFG, TAESD latent channels)
FAMILIES: dict[str, tuple] = {
    "sdxl": ("SDXL", SDXL_FULL, (77, 2048), 1280, {}, 50.0, 4),
    "sd35m": ("SD3", _mmdit(24, 384, list(range(13))), (154, 4096), 2048, {}, 50.0, 16),
    "sd35l": ("SD3", _mmdit(38, 192, []), (154, 4096), 2048, {}, 50.0, 16),
    "flux": ("Flux", {**fam.flux_config(), "depth": 19, "depth_single_blocks": 38}, (256, 4096), 768,
             {"guidance": 3.5}, 1.0, 16),
    "zimage": ("ZImage", {**fam.zimage_config(), "n_layers": 30}, (32, 2560), None, {}, 1.0, 16),
}  # fmt: skip


# The stand-ins' sizes (tests/family_test_models.py), for bench/gpu_check.py --smoke.
SMOKE_CONFIGS = {
    "sdxl": fam.SDXL_UNET_CONFIG, "sd35m": fam.mmdit_config(2), "sd35l": fam.mmdit_config(2),
    "flux": fam.flux_config(), "zimage": fam.zimage_config(),
}  # fmt: skip


def build(name: str, dtype: torch.dtype, device: torch.device | None = None, smoke: bool = False):
    """The family's full-size model (``smoke``: its stand-in's size) as a ModelPatcher with random
    weights, built on the CPU, loaded by ComfyUI onto ``device`` (default the CPU)."""
    sd_test_models.comfy_importable()
    import comfy.model_patcher
    import comfy.supported_models

    cls_name, unet_config, *_ = FAMILIES[name]
    if smoke:
        unet_config = SMOKE_CONFIGS[name]
    config = getattr(comfy.supported_models, cls_name)(dict(unet_config))
    config.set_inference_dtype(dtype, None)
    model = config.get_model({})
    sd_test_models._randomize_module_(model.diffusion_model, 0)
    for n, t in model.diffusion_model.state_dict(keep_vars=True).items():
        if (n.endswith(".scale") or n.endswith("pos_embed")) and t.ndim >= 1:
            t.data.fill_(1.0) if n.endswith(".scale") else t.data.normal_(0, 0.02)
    cpu = torch.device("cpu")
    return comfy.model_patcher.ModelPatcher(model, load_device=device or cpu, offload_device=cpu)


def parameters(name: str) -> int:
    sd_test_models.comfy_importable()
    import comfy.supported_models

    cls_name, unet_config, *_ = FAMILIES[name]
    config = getattr(comfy.supported_models, cls_name)(dict(unet_config))
    with torch.device("meta"):
        model = config.get_model({})
    return sum(p.numel() for p in model.diffusion_model.parameters())


def conditioning(name: str, gen: torch.Generator, device: torch.device | None = None) -> tuple[list, list]:
    """Random (positive, negative) CONDITIONING of the family's shapes, on ``device`` (default CPU)."""
    _, _, (tokens, width), pooled, extra, _, _ = FAMILIES[name]
    out = []
    for _ in range(2):
        opts = dict(extra)
        if pooled is not None:
            opts["pooled_output"] = torch.randn(1, pooled, generator=gen).to(device)
        if name == "zimage":
            opts["attention_mask"] = torch.ones(1, tokens, dtype=torch.long, device=device)
        out.append([[torch.randn(1, tokens, width, generator=gen).to(device), opts]])
    return out[0], out[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("family", nargs="?", choices=list(FAMILIES))
    ap.add_argument("--resolution", type=int, default=256)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--dtype", choices=("float32", "bfloat16"), default="float32")
    ap.add_argument("--list", action="store_true", help="parameter counts and memory at fp32 / bf16")
    args = ap.parse_args()
    if args.list or args.family is None:
        for name in FAMILIES:
            n = parameters(name)
            print(
                f"{name:7s} {n / 1e9:6.2f}B parameters: {4 * n / 2**30:5.1f} GiB fp32, "
                f"{2 * n / 2**30:5.1f} GiB bf16"
            )
        return
    dtype = getattr(torch, args.dtype)
    n = parameters(args.family)
    need = n * torch.finfo(dtype).bits // 8
    free = psutil.virtual_memory().available
    if need > 0.8 * free:
        print(f"{args.family}: {n / 1e9:.2f}B parameters need {need / 2**30:.1f} GiB in {args.dtype}; "
              f"{free / 2**30:.1f} GiB is free: not run")  # fmt: skip
        return
    g = comfy_inproc.guidance_module()
    t0 = time.perf_counter()
    model = build(args.family, dtype)
    *_, cfg, channels = FAMILIES[args.family]
    import comfy.sd

    vae = comfy.sd.VAE(sd=fam.taesd_family_state_dict(channels))
    seconds = time.perf_counter() - t0
    print(f"built random full-size {args.family} ({n / 1e9:.2f}B, {args.dtype}) in {seconds:.0f} s")
    gen = torch.Generator().manual_seed(0)
    positive, negative = conditioning(args.family, gen)
    guidance = Timed(g.ComfyGuidance(model, positive, negative, vae, cfg))
    mesh = RenderMesh.from_mesh(vase_mesh())
    light = EnvironmentLight(studio_environment())
    term = SDSTerm(guidance, light, SDSConfig(condition_mode=None, batch_size=args.batch, canonical_every=0))
    rows = sds_iterations(term, guidance, HashGridField(), mesh, args.resolution, args.steps, gen)
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    share = statistics.median(r["pack"] / r["total"] for r in rows)
    evals = args.batch * (2 if not math.isclose(cfg, 1.0) else 1)
    print(
        f"{args.family}: one SDS iteration, batch {args.batch} at {args.resolution}^2 "
        f"({evals} model evaluations), "
        f"median of {len(rows)}: total {med['total']:.1f} s, diffusion {med['diffusion']:.1f} s, encoder "
        f"{med['encoder']:.2f} s, pack {med['pack']:.2f} s ({100 * share:.1f} %); peak RSS "
        f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:.1f} GiB"
    )


if __name__ == "__main__":
    main()
