"""Write random-weight stand-ins of every model file the shipped workflows load, under the names and
folders those workflows use, so every graph can run end to end before gigabytes are downloaded.

    .venv/bin/python scripts/stand_in_models.py MODELS_DIR [--without-full-text-encoders]

MODELS_DIR is a ComfyUI ``models`` folder (or a new one to point ``--base-directory`` or
``extra_model_paths.yaml`` at). The files are built with ComfyUI's own classes and detected by its
loaders as their families (tests/sd_test_models.py, tests/family_test_models.py). **The weights are
random: every picture these files make is noise.** They test wiring, loading, memory and the pack's
own steps, not the result.

ComfyUI builds some text encoders at a fixed full size whatever the file holds, so their stand-ins
are full size too: CLIP-G (inside the SDXL and SD3.5 checkpoints, 1.4 GB), T5-XXL (4.8B parameters,
stored as fp8: 4.8 GB, with ComfyUI's ``scaled_fp8`` marker) and Qwen3-4B (4.0B parameters, bf16:
8 GB). Running FLUX.1 or Z-Image on them on a CPU needs about 16 GB of free RAM beside the models;
``--without-full-text-encoders`` leaves those two out (the pack's tests build them small in memory).
The whole set is about 22 GB; it prints one JSON line listing what it wrote.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

import family_test_models as fam  # noqa: E402
import sd_test_models as sd15  # noqa: E402
import torch  # noqa: E402

from flashtex.client.model_files import LOADER_FOLDERS  # noqa: E402

WARNING = "stand_in_models: RANDOM WEIGHTS - these files make noise, not pictures; they test wiring only"
DREAMSHAPER = "DreamShaper_8_pruned"  # the case the workflow asks for
FULL_TEXT_ENCODERS = ("t5xxl_fp8_e4m3fn_scaled.safetensors", "qwen_3_4b.safetensors")


def _full_t5_fp8(path: Path) -> Path:
    """T5-XXL at full size, weights fp8 e4m3 with a per-layer ``scale_weight`` (ComfyUI's
    ``scaled_fp8`` layout), built one tensor at a time so no fp32 copy of 4.8B values exists."""
    sd15.comfy_importable()
    import comfy.ops
    import comfy.text_encoders.t5
    from safetensors.torch import save_file

    config = json.loads((sd15.COMFY_DIR / "comfy" / "text_encoders" / "t5_config_xxl.json").read_text())
    shapes = sd15._shapes(
        lambda: comfy.text_encoders.t5.T5(config, None, None, comfy.ops.disable_weight_init)
    )
    gen = torch.Generator().manual_seed(11)
    out: dict[str, torch.Tensor] = {}
    for name, shape in shapes:
        if len(shape) == 2 and name != "shared.weight":
            w = torch.randn(
                shape, generator=gen, dtype=torch.float16
            )  # unit normals; the scale holds 1/sqrt(fan_in)
            out[name] = w.clamp_(-8, 8).to(torch.float8_e4m3fn)
            out[name[: -len("weight")] + "scale_weight"] = torch.tensor(1.0 / math.sqrt(shape[1]))
        elif name == "shared.weight":
            out[name] = (torch.randn(shape, generator=gen, dtype=torch.float16) * 0.5).contiguous()
        else:
            out[name] = torch.ones(shape, dtype=torch.float16)  # layer norms; T5 has no biases
    out["scaled_fp8"] = torch.empty(0, dtype=torch.float8_e4m3fn)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_file(out, str(path))
    return path


def _full_qwen3(path: Path) -> Path:
    """Qwen3-4B at full size (ComfyUI's fixed configuration), bf16."""
    sd15.comfy_importable()
    import comfy.ops
    import comfy.text_encoders.llama as llama

    shapes = sd15._shapes(lambda: llama.Qwen3_4B({}, None, None, comfy.ops.disable_weight_init))
    sd = sd15._random_tensors(shapes, 12, torch.bfloat16)
    for name, t in sd.items():
        if name.endswith("embed_tokens.weight"):
            t.mul_(0.02 * math.sqrt(t.shape[1]))
    return sd15._save(sd, path, None)


def builders(models: Path) -> dict[str, Callable[[], list[Path]]]:
    """What to write for each file name a shipped workflow asks for (lower case)."""
    files: dict[str, tuple[Callable, str, str]] = {  # name -> (writer of one file, folder, file name)
        "v1-5-pruned-emaonly.safetensors": (sd15.save_tiny_checkpoint, "checkpoints", ""),
        "dreamshaper_8_pruned.safetensors": (
            sd15.save_tiny_checkpoint,
            "checkpoints",
            "DreamShaper_8_pruned",
        ),
        "lightcontrolnet.safetensors": (sd15.save_diffusers_controlnet, "controlnet", ""),
        "control_v11f1p_sd15_depth.pth": (sd15.save_tiny_controlnet_pth, "controlnet", ""),
        "sd_xl_base_1.0.safetensors": (fam.save_sdxl_checkpoint, "checkpoints", ""),
        "control-lora-depth-rank128.safetensors": (fam.save_sdxl_control_lora, "controlnet", ""),
        "sd3.5_large_fp8_scaled.safetensors": (fam.save_sd35_checkpoint, "checkpoints", ""),
        "sd3.5_large_controlnet_depth.safetensors": (fam.save_sd35_controlnet, "controlnet", ""),
        "flux1-dev.safetensors": (fam.save_flux_dev, "diffusion_models", ""),
        "clip_l.safetensors": (sd15.save_random_clip_l, "text_encoders", ""),
        "t5xxl_fp8_e4m3fn_scaled.safetensors": (_full_t5_fp8, "text_encoders", ""),
        "ae.safetensors": (fam.save_flux_vae, "vae", ""),
        "flux-depth-controlnet-v3.safetensors": (fam.save_flux_depth_controlnet, "controlnet", ""),
        "z_image_turbo_bf16.safetensors": (fam.save_zimage, "diffusion_models", ""),
        "qwen_3_4b.safetensors": (_full_qwen3, "text_encoders", ""),
    }
    out: dict[str, Callable[[], list[Path]]] = {}
    for name, (write, folder, stem) in files.items():
        target = models / folder / (f"{stem}{Path(name).suffix}" if stem else name)
        out[name] = lambda write=write, target=target: [write(target)]
    approx = models / "vae_approx"
    out["taesd"] = lambda: list(sd15.save_taesd_vae_approx(approx))
    for name, channels in (("taesdxl", 4), ("taesd3", 16), ("taef1", 16)):
        out[name] = lambda name=name, channels=channels: fam.save_vae_approx(approx, name, channels)
    return out


def workflow_files(api_dir: Path = REPO / "workflows" / "api") -> dict[str, list[str]]:
    """Every model file name the shipped API workflows load, with the workflows that load it."""
    found: dict[str, list[str]] = {}
    for path in sorted(api_dir.glob("*.json")):
        for node in json.loads(path.read_text()).values():
            for (cls, name), _folder in LOADER_FOLDERS.items():
                value = node["inputs"].get(name)
                if node["class_type"] == cls and isinstance(value, str):
                    found.setdefault(value.lower(), []).append(path.stem)
    return found


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models_dir", type=Path, help="a ComfyUI models folder")
    ap.add_argument(
        "--without-full-text-encoders", action="store_true", help=f"leave out {', '.join(FULL_TEXT_ENCODERS)}"
    )
    args = ap.parse_args()
    print(WARNING, file=sys.stderr)
    table = builders(args.models_dir)
    needed = workflow_files()
    unknown = sorted(set(needed) - set(table))
    if unknown:
        print(
            f"stand_in_models: no stand-in for {unknown} (loaded by {[needed[u] for u in unknown]})",
            file=sys.stderr,
        )
        return 2
    written: dict[str, list[str]] = {}
    for name in needed:
        if args.without_full_text_encoders and name in FULL_TEXT_ENCODERS:
            print(f"stand_in_models: skipping {name} (--without-full-text-encoders)", file=sys.stderr)
            continue
        start = time.perf_counter()
        paths = table[name]()
        sizes = ", ".join(f"{p.stat().st_size / 1e9:.2f} GB" for p in paths)
        print(f"stand_in_models: {name}: {sizes} in {time.perf_counter() - start:.0f} s", file=sys.stderr)
        written[name] = [str(p) for p in paths]
    print(json.dumps({"random_weights": True, "warning": WARNING, "files": written}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
