"""Where the model files of FlashTex's workflows are published, and which ComfyUI folder each goes in.

:data:`MODEL_FILES` is the one publication table: keyed by the name a workflow asks ComfyUI
for (lower case, file name only), it says what the file is, the Hugging Face repository and
file(s) to download, the ``ComfyUI/models/<folder>`` to put it in and, where the download has
another name, what to save it as.

:func:`check_workflow` compares a workflow's loader inputs with a server's ``/object_info`` and
:func:`format_problems` writes the report users see, all missing files at once.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from .node_defs import input_def


@dataclass(frozen=True)
class ModelFile:
    """A published model file (or set of files)."""

    title: str
    repo: str  # Hugging Face repository
    files: tuple[str, ...]  # file(s) to download from it
    folder: str  # ComfyUI/models/<folder>
    save_as: tuple[str, ...] = ()  # names to give the downloads there (default: their own)
    note: str = ""
    size_gb: float = 0.0  # download size as the publisher lists it, approximate; 0: not given

    def size_text(self) -> str:
        """The size for people: "6.9 GB", "10 MB", or "-" when not given."""
        if not self.size_gb:
            return "-"
        return f"{self.size_gb * 1000:.0f} MB" if self.size_gb < 0.1 else f"{self.size_gb:g} GB"

    def urls(self) -> list[str]:
        return [f"https://huggingface.co/{self.repo}/resolve/main/{f}" for f in self.files]


MODEL_FILES: dict[str, ModelFile] = {
    "lightcontrolnet.safetensors": ModelFile(
        "LightControlNet (FlashTex)",
        "kangled/lightcontrolnet",
        ("diffusion_pytorch_model.safetensors",),
        "controlnet",
        ("lightcontrolnet.safetensors",),
        "the repository is in diffusers layout; only this one file is needed",
    ),
    "v1-5-pruned-emaonly.safetensors": ModelFile(
        "Stable Diffusion 1.5",
        "stable-diffusion-v1-5/stable-diffusion-v1-5",
        ("v1-5-pruned-emaonly.safetensors",),
        "checkpoints",
    ),
    "dreamshaper_8_pruned.safetensors": ModelFile(
        "DreamShaper 8 (SD1.5)", "Lykon/DreamShaper", ("DreamShaper_8_pruned.safetensors",), "checkpoints"
    ),
    "control_v11f1p_sd15_depth.pth": ModelFile(
        "ControlNet 1.1 depth (SD1.5)",
        "lllyasviel/ControlNet-v1-1",
        ("control_v11f1p_sd15_depth.pth",),
        "controlnet",
    ),
    "taesd": ModelFile(
        "TAESD (tiny SD1.5 autoencoder)",
        "madebyollin/taesd",
        ("taesd_encoder.pth", "taesd_decoder.pth"),
        "vae_approx",
        note="VAELoader lists 'taesd' once both files are in models/vae_approx",
    ),
    "sd_xl_base_1.0.safetensors": ModelFile(
        "Stable Diffusion XL 1.0 base",
        "stabilityai/stable-diffusion-xl-base-1.0",
        ("sd_xl_base_1.0.safetensors",),
        "checkpoints",
        (),
        "",
        6.9,
    ),
    "control-lora-depth-rank128.safetensors": ModelFile(
        "Control-LoRA depth (SDXL)",
        "stabilityai/control-lora",
        ("control-LoRAs-rank128/control-lora-depth-rank128.safetensors",),
        "controlnet",
        ("control-lora-depth-rank128.safetensors",),
        "",
        0.4,
    ),
    "taesdxl": ModelFile(
        "TAESDXL (tiny SDXL autoencoder)",
        "madebyollin/taesd",
        ("taesdxl_encoder.pth", "taesdxl_decoder.pth"),
        "vae_approx",
        (),
        "VAELoader lists 'taesdxl' once both files are in models/vae_approx",
        0.01,
    ),
    "sd3.5_large_fp8_scaled.safetensors": ModelFile(
        "Stable Diffusion 3.5 Large, fp8, with its text encoders",
        "Comfy-Org/stable-diffusion-3.5-fp8",
        ("sd3.5_large_fp8_scaled.safetensors",),
        "checkpoints",
        (),
        "",
        15,
    ),
    "sd3.5_large_controlnet_depth.safetensors": ModelFile(
        "SD3.5 Large depth ControlNet",
        "stabilityai/stable-diffusion-3.5-controlnets",
        ("sd3.5_large_controlnet_depth.safetensors",),
        "controlnet",
        (),
        "",
        8.6,
    ),
    "taesd3": ModelFile(
        "TAESD3 (tiny SD3 autoencoder)",
        "madebyollin/taesd",
        ("taesd3_encoder.pth", "taesd3_decoder.pth"),
        "vae_approx",
        (),
        "VAELoader lists 'taesd3' once both files are in models/vae_approx",
        0.01,
    ),
    "flux1-dev.safetensors": ModelFile(
        "FLUX.1 [dev]",
        "black-forest-labs/FLUX.1-dev",
        ("flux1-dev.safetensors",),
        "diffusion_models",
        (),
        "",
        24,
    ),
    "clip_l.safetensors": ModelFile(
        "CLIP-L text encoder",
        "comfyanonymous/flux_text_encoders",
        ("clip_l.safetensors",),
        "text_encoders",
        (),
        "",
        0.25,
    ),
    "t5xxl_fp8_e4m3fn_scaled.safetensors": ModelFile(
        "T5-XXL text encoder, fp8",
        "comfyanonymous/flux_text_encoders",
        ("t5xxl_fp8_e4m3fn_scaled.safetensors",),
        "text_encoders",
        (),
        "",
        5.2,
    ),
    "ae.safetensors": ModelFile(
        "FLUX.1 autoencoder (also Z-Image's)",
        "black-forest-labs/FLUX.1-schnell",
        ("ae.safetensors",),
        "vae",
        (),
        "",
        0.34,
    ),
    "flux-depth-controlnet-v3.safetensors": ModelFile(
        "XLabs FLUX.1 depth ControlNet v3",
        "XLabs-AI/flux-controlnet-collections",
        ("flux-depth-controlnet-v3.safetensors",),
        "controlnet",
        (),
        "",
        1.5,
    ),
    "taef1": ModelFile(
        "TAEF1 (tiny FLUX.1 autoencoder)",
        "madebyollin/taesd",
        ("taef1_encoder.pth", "taef1_decoder.pth"),
        "vae_approx",
        (),
        "VAELoader lists 'taef1' once both files are in models/vae_approx",
        0.01,
    ),
    "z_image_turbo_bf16.safetensors": ModelFile(
        "Z-Image Turbo",
        "Comfy-Org/z_image_turbo",
        ("split_files/diffusion_models/z_image_turbo_bf16.safetensors",),
        "diffusion_models",
        ("z_image_turbo_bf16.safetensors",),
        "",
        12.3,
    ),
    "qwen_3_4b.safetensors": ModelFile(
        "Qwen3-4B text encoder (Z-Image)",
        "Comfy-Org/z_image_turbo",
        ("split_files/text_encoders/qwen_3_4b.safetensors",),
        "text_encoders",
        ("qwen_3_4b.safetensors",),
        "",
        8,
    ),
}

# Loader inputs whose options are files of a models/ folder: (node class, input) -> folder.
LOADER_FOLDERS: dict[tuple[str, str], str] = {
    ("CheckpointLoaderSimple", "ckpt_name"): "checkpoints",
    ("CheckpointLoader", "ckpt_name"): "checkpoints",
    ("ImageOnlyCheckpointLoader", "ckpt_name"): "checkpoints",
    ("ControlNetLoader", "control_net_name"): "controlnet",
    ("DiffControlNetLoader", "control_net_name"): "controlnet",
    ("VAELoader", "vae_name"): "vae",
    ("UNETLoader", "unet_name"): "diffusion_models",
    ("CLIPLoader", "clip_name"): "text_encoders",
    ("DualCLIPLoader", "clip_name1"): "text_encoders",
    ("DualCLIPLoader", "clip_name2"): "text_encoders",
    ("CLIPVisionLoader", "clip_name"): "clip_vision",
    ("LoraLoader", "lora_name"): "loras",
    ("LoraLoaderModelOnly", "lora_name"): "loras",
    ("UpscaleModelLoader", "model_name"): "upscale_models",
}

MODEL_EXTENSIONS = (".safetensors", ".ckpt", ".pt", ".pth", ".bin", ".sft", ".gguf", ".onnx")


def published(name: str) -> ModelFile | None:
    """The :data:`MODEL_FILES` entry for a name a workflow asks for (sub-folders and case ignored)."""
    key = os.path.basename(name.replace("\\", "/")).lower()
    if key in MODEL_FILES:
        return MODEL_FILES[key]
    if "lightcontrolnet" in key:
        return MODEL_FILES["lightcontrolnet.safetensors"]
    return None


@dataclass(frozen=True)
class WorkflowProblem:
    """Something a server lacks for a workflow: a node class, a model file or a combo choice."""

    node_id: str
    class_type: str
    input_name: str | None
    value: str | None
    kind: str  # "node", "model" or "choice"
    folder: str | None = None


def check_workflow(graph: dict, object_info: dict, skip: set[tuple[str, str]] = frozenset()) -> list:
    """Every node class the server lacks and every combo input (model files among them) whose
    value is not one of the server's options; ``skip`` names ``(class, input)`` pairs to leave
    out (e.g. the mesh file, uploaded later). Returns a list of :class:`WorkflowProblem`."""
    problems = []
    for node_id, node in graph.items():
        class_type = node.get("class_type", "")
        info = object_info.get(class_type)
        if info is None:
            problems.append(WorkflowProblem(str(node_id), class_type, None, None, "node"))
            continue
        for name, value in (node.get("inputs") or {}).items():
            if not isinstance(value, str) or (class_type, name) in skip:
                continue
            inp = input_def(object_info, class_type, name)
            if inp is None or inp.choices is None or value in inp.choices:
                continue
            entry = published(value)
            folder = LOADER_FOLDERS.get((class_type, name))
            if entry is not None:
                folder = entry.folder
            is_model = folder is not None or value.lower().endswith(MODEL_EXTENSIONS)
            kind = "model" if is_model else "choice"
            problems.append(WorkflowProblem(str(node_id), class_type, name, value, kind, folder))
    return problems


def format_problems(problems: list, server: str, folders: dict[str, list[str]] | None = None) -> str:
    """The report for :func:`check_workflow`'s problems: what is missing, where it goes, where to get it.

    ``folders`` is the server's own ``/internal/folder_paths`` (the folders it really reads each
    kind of model from); without it a file is said to go in ``ComfyUI/models/<folder>/``.
    """
    folders = folders or {}

    def where_to(folder: str) -> str:
        paths = folders.get(folder) or []
        return paths[0].rstrip("/\\") + "/" if paths else f"ComfyUI/models/{folder}/"

    models = [p for p in problems if p.kind == "model"]
    lines = []
    if models:
        names = sorted({p.value for p in models})
        lines.append(
            f"ComfyUI at {server} lacks {len(names)} model file{'s' if len(names) != 1 else ''} "
            "this workflow needs:"
        )
        for value in names:
            users = [p for p in models if p.value == value]
            where = ", ".join(f"node {p.node_id} {p.class_type}.{p.input_name}" for p in users)
            entry = published(value)
            folder = users[0].folder
            into = where_to(folder) if folder else "the models folder for that loader"
            lines.append(f"  - {value} ({where}): put it in {into}")
            if entry is None:
                lines.append("      not a file FlashTex publishes: get it where the workflow's author says")
                continue
            lines.append(
                f"      {entry.title}: Hugging Face {entry.repo} (https://huggingface.co/{entry.repo})"
            )
            for i, (file, url) in enumerate(zip(entry.files, entry.urls(), strict=True)):
                save_as = entry.save_as[i] if i < len(entry.save_as) else file
                rename = f", saved as {save_as}" if save_as != file else ""
                lines.append(f"      download {url} into {where_to(entry.folder)}{rename}")
            if entry.note:
                lines.append(f"      ({entry.note})")
        lines.append("  ComfyUI lists new model files without a restart; refresh or restart it if not.")
    for p in problems:
        if p.kind == "node":
            lines.append(
                f"node {p.node_id} is a {p.class_type}, which ComfyUI at {server} does not have: "
                "install the custom node pack that provides it and restart ComfyUI"
            )
        elif p.kind == "choice":
            lines.append(
                f"node {p.node_id} {p.class_type}.{p.input_name} = {p.value!r} is not one of the "
                f"server's options for that input"
            )
    return "\n".join(lines)
