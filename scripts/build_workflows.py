# ruff: noqa: E501  (the notes are Markdown shown in the graph: one paragraph a line)
"""Write the example workflows: each graph is described once below, and its UI file
(``workflows/<name>.json``, what artists open) and API file (``workflows/api/<name>.json``, what
``POST /prompt`` and ``python -m flashtex queue`` take) are generated from it with the node
definitions of a real ComfyUI server (``/object_info``), so widget order and defaults match the
code. Inputs a graph does not set get the node's default.

    .venv/bin/python scripts/build_workflows.py [--server http://127.0.0.1:8188]

Without ``--server`` it starts a private ComfyUI from .venv (flashtex/client/server.py) and stops it.
tests/test_workflows.py and tests/test_frontend.py check the files this writes.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from flashtex.client.model_files import LOADER_FOLDERS, MODEL_FILES  # noqa: E402
from flashtex.client.node_defs import extra_sockets, node_inputs, output_types, widget_slots  # noqa: E402
from flashtex.client.server import object_info_of  # noqa: E402

POSITIVE = "a hand-painted wooden treasure chest with iron fittings, highly detailed"
NEGATIVE = "blurry, low quality, shadows, highlights, reflections, text, watermark"
SDS_DEFAULTS = {"cfg": 50.0, "warmup": 50, "batch_size": 4}

MODELS_NOTE = """
**Model files** (ComfyUI/models/...):

| file | folder | from (Hugging Face) | size |
|---|---|---|---|
{rows}

`python -m flashtex texture MESH "PROMPT"` checks these on the server and lists what is missing.
"""
# Preview3D's three.js viewer needs room to show the GLB.
VIEWER_SIZE = [420, 480]
# Nodes that web/flashtex.js gives an upload button (a widget the schema does not list).
UPLOAD_BUTTONS = ("FlashTexLoadMesh", "FlashTexEnvironmentLight")
# Keys of flashtex.client.model_files.MODEL_FILES, the one publication table.
FILES = {
    "sd15": "v1-5-pruned-emaonly.safetensors",
    "dreamshaper": "dreamshaper_8_pruned.safetensors",
    "light": "lightcontrolnet.safetensors",
    "depth": "control_v11f1p_sd15_depth.pth",
    "taesd": "taesd",
    "sdxl": "sd_xl_base_1.0.safetensors",
    "sdxl_depth": "control-lora-depth-rank128.safetensors",
    "taesdxl": "taesdxl",
    "sd35": "sd3.5_large_fp8_scaled.safetensors",
    "sd35_depth": "sd3.5_large_controlnet_depth.safetensors",
    "taesd3": "taesd3",
    "flux": "flux1-dev.safetensors",
    "clip_l": "clip_l.safetensors",
    "t5": "t5xxl_fp8_e4m3fn_scaled.safetensors",
    "flux_depth": "flux-depth-controlnet-v3.safetensors",
    "taef1": "taef1",
    "zimage": "z_image_turbo_bf16.safetensors",
    "qwen3": "qwen_3_4b.safetensors",
    "ae": "ae.safetensors",
}


def models_note(*keys: str) -> str:
    rows = []
    for key in keys:
        m = MODEL_FILES[FILES[key]]
        names = " + ".join(f"`{n}`" for n in (m.save_as or m.files))
        if m.save_as:
            names += f" (download {' + '.join(f'`{f}`' for f in m.files)} and rename)"
        if m.note:
            names += f"; {m.note}"
        rows.append(f"| {names} | `{m.folder}` | `{m.repo}` | {m.size_text()} |")
    return MODELS_NOTE.format(rows="\n".join(rows))


MESH_NOTE = (
    "**Mesh:** **FlashTex LoadMesh** opens on `built-in: vase`, a sample to try the graph on. For your own, "
    "click *upload mesh* on that node (or drop a GLB / glTF / OBJ / PLY / STL on the canvas): it goes to "
    "`input/3d/` and is selected. UVs are made if the mesh has none."
)
RESULT_NOTE = (
    "**Result:** the GLB is written to `output/{prefix}_*.glb` and shown in **Preview3D**; open it in Blender "
    "or any glTF viewer."
)
MISSING_NOTE = (
    "**A model file missing?** Queueing stops at its loader with *Value not in list*. Put the file in the "
    "folder the table gives and press *r* (refresh) or restart ComfyUI; `python -m flashtex texture MESH "
    '"PROMPT"` lists every missing file on a server at once.'
)
SDS_TIMES = (
    "**Time:** GPU times are not measured yet (no GPU with the real weights has run this graph). On a CPU the "
    "diffusion model makes stage 1 and SDS impractically slow: use a GPU."
)
SETTINGS_NOTE = (
    "SDSOptimize shows only iterations, resolution and seed: the SDS knobs are on **SDSGuidance**, the loss "
    "weights, jitters, fill, occlusion, pixels a step, the specular and warm-up on **Stage2Settings**."
)

# Parts of the text-to-texture graphs, by node id.
MESH, LIGHT, CONDITION, CKPT, POS, NEG, CN, APPLY, LATENT, SAMPLER, DECODE, SHEET, SPLIT = (
    "1", "2", "3", "4", "5", "6", "7", "8", "9", "10", "11", "12", "13",
)  # fmt: skip


def text_to_texture(checkpoint: str, control: str, depth: bool) -> dict:
    """Stage 1 (reference sheet from the ControlNet) and stage 2 (SDS) on a checkpoint."""
    mode = "depth" if depth else "light"
    graph = {
        MESH: ("FlashTexLoadMesh", {"mesh_file": "built-in: vase"}, None),
        LIGHT: ("FlashTexEnvironmentLight", {}, None),
        CONDITION: (
            "FlashTexRenderLightCondition",
            {"mesh": [MESH, 0], "light": [LIGHT, 0], "mode": mode},
            None,
        ),
        CKPT: ("CheckpointLoaderSimple", {"ckpt_name": checkpoint}, None),
        POS: ("FlashTexTextEncode", {"clip": [CKPT, 1], "text": POSITIVE}, "Positive prompt"),
        NEG: ("CLIPTextEncode", {"clip": [CKPT, 1], "text": NEGATIVE}, "Negative prompt"),
        CN: ("ControlNetLoader", {"control_net_name": control}, None),
        APPLY: (
            "FlashTexLightControlNetApply",
            {
                "positive": [POS, 0],
                "negative": [NEG, 0],
                "control_net": [CN, 0],
                "image": [CONDITION, 0],
                "strength": 0.8 if depth else 1.0,
            },
            None,
        ),
        LATENT: ("EmptyLatentImage", {"width": 1024, "height": 1024, "batch_size": 1}, None),
        SAMPLER: (
            "KSampler",
            {
                "model": [CKPT, 0],
                "positive": [APPLY, 0],
                "negative": [APPLY, 1],
                "latent_image": [LATENT, 0],
                "seed": 0,
                "steps": 20,
                "cfg": 9.0 if depth else 7.5,
                "sampler_name": "dpmpp_2m",
                "scheduler": "karras",
            },
            None,
        ),
        DECODE: ("VAEDecode", {"samples": [SAMPLER, 0], "vae": [CKPT, 2]}, None),
        SHEET: ("PreviewImage", {"images": [DECODE, 0]}, "Reference sheet"),
        SPLIT: ("FlashTexGridSplit", {"image": [DECODE, 0]}, None),
        "14": ("FlashTexHashGridTexture", {}, None),
        "15": ("VAELoader", {"vae_name": "taesd"}, "TAESD (SDS encoder)"),
        "16": (
            "FlashTexSDSGuidance",
            {
                "model": [CKPT, 0],
                "positive": [APPLY, 0],
                "negative": [APPLY, 1],
                "vae": ["15", 0],
                "sds_control": [APPLY, 2],
            },
            None,
        ),
        "17": ("FlashTexStage2Settings", {}, None),
        "18": (
            "FlashTexSDSOptimizeV2",
            {
                "mesh": [MESH, 0],
                "texture": ["14", 0],
                "reference_views": [SPLIT, 0],
                "views": [CONDITION, 1],
                "light": [CONDITION, 2],
                "guidance": ["16", 0],
                "settings": ["17", 0],
            },
            None,
        ),
        **result_nodes("19", ["18", 1], ["18", 0], "flashtex/texture", None if depth else [LIGHT, 0]),
    }
    return graph


def result_nodes(first: str, mesh: list, texture: list, prefix: str, turntable_light: list | None) -> dict:
    """BakeUV, ExportGLB and Preview3D of the GLB; with a light, a relight turntable of the bake."""
    bake, export, preview, turn, save = (str(int(first) + k) for k in range(5))
    nodes = {
        bake: ("FlashTexBakeUV", {"mesh": mesh, "texture": texture, "resolution": 2048}, None),
        export: ("FlashTexExportGLB", {"baked": [bake, 0], "filename_prefix": prefix}, None),
        preview: ("Preview3D", {"model_file": [export, 0]}, "The GLB"),
    }
    if turntable_light is not None:
        nodes[turn] = (
            "FlashTexRenderTurntable",
            {"baked": [bake, 0], "light": turntable_light, "orbit": "light"},
            "Relight turntable",
        )
        nodes[save] = (
            "SaveAnimatedWEBP",
            {"images": [turn, 0], "filename_prefix": f"{prefix}_turntable", "fps": 12.0, "quality": 90},
            None,
        )
    return nodes


RELIGHTABLE_NOTE = """## FlashTex: relightable texture from a prompt

1. {mesh}
2. Write the prompt in **Positive prompt** (FlashTex TextEncode: SDS also gets it with *front / side / back view* appended).
3. Queue. Stage 1 renders the mesh under three materials (RenderLightCondition), LightControlNet turns that into four reference views (KSampler, see *Reference sheet*); stage 2 (SDSOptimize, 400 steps) fits a PBR texture to them and distils the model at random views under random light; BakeUV + ExportGLB write the GLB with albedo, roughness, metallic and normal maps, and *Relight turntable* turns the light around it.

{result}

{settings}
{models}
{missing}

{times}

Defaults are the paper's (CFG 50, t 0.1 -> 0.02, ControlNet strength 1 -> 0, batch 4 at 512^2).
"""

DEPTH_NOTE = """## FlashTex: fast depth-ControlNet variant

The paper's faster, non-relightable variant: the stock SD1.5 depth ControlNet conditions on depth renders and SDS shades plain albedo (RenderLightCondition in `depth` mode; LightControlNetApply reads the mode from its sheet). Lighting may end up baked into the albedo.

1. {mesh}
2. Prompt in **Positive prompt**; queue.

{result}

{settings}
{models}
{missing}

{times}
"""

DREAMSHAPER_NOTE = """## FlashTex on DreamShaper 8

The relightable graph on another SD1.5 fine-tune: any SD1.5 checkpoint works in **Load Checkpoint**; LightControlNet stays the same.

1. {mesh}
2. Prompt in **Positive prompt**; queue.

{result}

{settings}
{models}
{missing}

{times}
"""

REFERENCE_NOTE = """## FlashTex: texture from your own reference images

No diffusion model: stage 2 fits the texture to views you bring: renders, photos or paint-overs, made at cameras the graph knows. It opens on a sample: *Sample reference views* renders a striped material on the built-in vase, and the graph recovers it.

1. {mesh}
2. **Your views**, in five steps: (a) export the cameras: `python -m flashtex views MESH -o kit/` (or a **FlashTex ExportViews** node) writes `rig.glb` (the mesh and one camera per view, for Blender or three.js), `cameras.json`, the condition images and `template_sheet.png`; (b) render or paint the views through those cameras, square, on a transparent background, and tile them row by row into one sheet (the template's layout: front, back, left raised, right raised); (c) upload the sheet in *Your reference views* (**FlashTex LoadReferenceViews**, `sheet`); its alpha says which pixels count; (d) queue; (e) the GLB is in Preview3D. `built-in: vase views` is such a sheet of the vase. Views made at other cameras (your own Blender cameras, any number, fov or distance): put their rig (a glTF with cameras, or `cameras.json`) in the input folder and pick it as LoadReferenceViews' `rig`, with rows x cols to match.
3. Queue: SDSOptimize (reconstruction + smoothness), BakeUV and ExportGLB.

{result}

**Time on a CPU** (this graph as shipped, 2 cores): {ref_cpu}. GPU times are not measured yet.

Stage2Settings turns `occlusion` on here: the mesh's own shadows (contact shadows, the light a part hides from its neighbour) are modelled, so a path tracer's or a camera's shadows stay out of the albedo. Set **FlashTex EnvironmentLight** to the light the views were made under; any other lighting in them ends up in the albedo, so flat, even light works best.

`jitter_deg` is 0 here (the views are taken to be exact: renders or photos at these cameras) and `pixel_jitter` 1 fits each whole pixel. For views that do not line up exactly with the mesh (generated, painted over), set `jitter_deg` to 1.

Metal or paint: `lambda_parts` is 100 here and HashGridTexture's `ranges` is `gltf` (base colour and metallic up to 1, as copper, gold and aluminium need). Each separate piece of the mesh first gets the one material that best renders its views, the texture starts there, and each piece's metallic and roughness stay near it while the albedo takes the detail: a piece's pixels together tell whether its colour is in its reflections (metal) or its diffuse light (paint), which one pixel cannot. A single piece painted in several materials (a one-piece mesh with a metal trim) is held to one metallic: set `lambda_parts` to 0 for it.

Four views leave parts of most meshes unseen (the underside, the insides of rings): `lambda_fill` paints them like the nearest surface a view sees clearly. Set it to 0 to leave them as the texture starts.
"""

RELIGHT_NOTE = """## FlashTex relight preview

Turn the light around a mesh you **already textured** and save the frames as an animated WebP. No model files are needed.

1. **FlashTex LoadMesh**: click *upload mesh* and pick a textured GLB / glTF (for example one FlashTex ExportGLB wrote: download it from Preview3D or `output/flashtex/`). It opens on `built-in: textured vase`, a sample with stripes baked in.
2. Optional: an `.hdr` / `.exr` lat-long environment: click *upload environment* on **FlashTex EnvironmentLight** (or keep the built-in studio).

**What happens:** **FlashTex MeshMaterial** takes the file's own base-colour, metallic-roughness and normal textures (missing ones: roughness 0.5, metallic 0, flat), RenderTurntable renders `frames` images with the light turning (`orbit = light`), SaveAnimatedWEBP writes `output/flashtex/relight_preview_*.webp`.

Highlights should move over a still texture: if shading stays put, light is baked into the albedo.

**Time on a CPU:** {relight_cpu}."""

# Measured with bench/bench_workflows.py on this project's 2-core CPU machine (docs/benchmarks.md).
CPU_TIMES = {
    "ref_cpu": "about 10 min (594 s in one run: one material a part, 400 iterations at 4 x 512^2 with "
    "occlusion, a quarter of the pixels a step on the CPU, a 2048^2 bake and a 24-frame turntable)",
    "relight_cpu": "8 s (median of 3 runs: the built-in textured vase, 24 frames at 512^2)",
}


def text_note(template: str, *models: str) -> str:
    return template.format(
        mesh=MESH_NOTE,
        result=RESULT_NOTE.format(prefix="flashtex/texture"),
        settings=SETTINGS_NOTE,
        models=models_note(*models),
        missing=MISSING_NOTE,
        times=SDS_TIMES,
    )


# The model families beside SD1.5: each paints a 2x2 sheet of 1024^2 views (2048^2) with its own depth
# control, and guides SDS with the same model at 1024^2 (the albedo variant: a depth ControlNet judges
# geometry, not light). Z-Image has no structure control in core ComfyUI 0.3.75, so its graph refines
# LightControlNet's SD1.5 sheet instead (img2img) and its SDS runs without a ControlNet, shaded.
BIG_SHEET, BIG_VIEW = 2048, 1024


def family_stage2(
    model: list,
    positive: list,
    negative: list,
    sds_vae: str,
    cfg: float,
    control: list | None,
    sheet: list,
    prefix: str,
) -> dict:
    """GridSplit of ``sheet``, the hash grid, SDS from ``model`` through ``sds_vae``, SDSOptimize at
    1024^2 and the result nodes (ids 30 and up)."""
    guidance = {"model": model, "positive": positive, "negative": negative, "vae": ["31", 0], "cfg": cfg}
    if control is not None:
        guidance["sds_control"] = control
    return {
        "30": ("FlashTexGridSplit", {"image": sheet}, None),
        "31": ("VAELoader", {"vae_name": sds_vae}, f"{sds_vae.upper()} (SDS encoder)"),
        "32": ("FlashTexHashGridTexture", {}, None),
        "33": ("FlashTexSDSGuidance", guidance, None),
        "34": ("FlashTexStage2Settings", {}, None),
        "35": (
            "FlashTexSDSOptimizeV2",
            {
                "mesh": [MESH, 0],
                "texture": ["32", 0],
                "reference_views": ["30", 0],
                "views": [CONDITION, 1],
                "light": [CONDITION, 2],
                "guidance": ["33", 0],
                "settings": ["34", 0],
                "resolution": BIG_VIEW,
            },
            None,
        ),  # fmt: skip
        **result_nodes("36", ["35", 1], ["35", 0], prefix, [LIGHT, 0] if control is None else None),
    }


def depth_family(
    loaders: dict,
    model: list,
    clip: list,
    vae: list,
    control_file: str,
    latent: str,
    sampler: dict,
    sds_vae: str,
    sds_cfg: float,
    strength: float,
    control_vae: bool = False,
    flux_guidance: float | None = None,
    prefix: str = "flashtex/texture",
) -> dict:
    """Stage 1 on a depth sheet with the family's ControlNet, stage 2 with SDS from the same model."""
    positive = [POS, 0]
    graph = {
        MESH: ("FlashTexLoadMesh", {"mesh_file": "built-in: vase"}, None),
        LIGHT: ("FlashTexEnvironmentLight", {}, None),
        CONDITION: (
            "FlashTexRenderLightCondition",
            {"mesh": [MESH, 0], "light": [LIGHT, 0], "mode": "depth", "tile_size": BIG_VIEW},
            None,
        ),
        **loaders,
        POS: ("FlashTexTextEncode", {"clip": clip, "text": POSITIVE}, "Positive prompt"),
        NEG: ("CLIPTextEncode", {"clip": clip, "text": NEGATIVE}, "Negative prompt"),
        CN: ("ControlNetLoader", {"control_net_name": control_file}, None),
    }
    if flux_guidance is not None:
        graph["20"] = ("FluxGuidance", {"conditioning": [POS, 0], "guidance": flux_guidance}, None)
        positive = ["20", 0]
    apply = {"positive": positive, "negative": [NEG, 0], "control_net": [CN, 0], "image": [CONDITION, 0],
             "strength": strength}  # fmt: skip
    if control_vae:
        apply["vae"] = vae
    graph.update({
        APPLY: ("FlashTexLightControlNetApply", apply, None),
        LATENT: (latent, {"width": BIG_SHEET, "height": BIG_SHEET, "batch_size": 1}, None),
        SAMPLER: (
            "KSampler",
            {"model": model, "positive": [APPLY, 0], "negative": [APPLY, 1], "latent_image": [LATENT, 0],
             "seed": 0, **sampler},
            None,
        ),
        DECODE: ("VAEDecode", {"samples": [SAMPLER, 0], "vae": vae}, None),
        SHEET: ("PreviewImage", {"images": [DECODE, 0]}, "Reference sheet"),
    })  # fmt: skip
    graph.update(
        family_stage2(model, [APPLY, 0], [APPLY, 1], sds_vae, sds_cfg, [APPLY, 2], [DECODE, 0], prefix)
    )
    return graph


def zimage_refine() -> dict:
    """LightControlNet's SD1.5 sheet (4 x 512^2), upscaled to 2048^2 and repainted by Z-Image at low
    denoise, so the views keep the geometry and the even light stage 1 gave them; SDS from Z-Image."""
    graph = text_to_texture("v1-5-pruned-emaonly.safetensors", "lightcontrolnet.safetensors", depth=False)
    graph = {k: v for k, v in graph.items() if k in (MESH, LIGHT, CONDITION, CKPT, POS, NEG, CN, APPLY, LATENT,
                                                     SAMPLER, DECODE, SHEET)}  # fmt: skip
    graph[SHEET] = ("PreviewImage", {"images": [DECODE, 0]}, "SD1.5 sheet")
    graph.update({
        "20": ("ImageScale", {"image": [DECODE, 0], "upscale_method": "lanczos", "width": BIG_SHEET,
                              "height": BIG_SHEET, "crop": "disabled"}, None),
        "21": ("UNETLoader", {"unet_name": FILES["zimage"]}, None),
        "22": ("CLIPLoader", {"clip_name": FILES["qwen3"], "type": "lumina2"}, None),
        "23": ("VAELoader", {"vae_name": FILES["ae"]}, None),
        "24": ("FlashTexTextEncode", {"clip": ["22", 0], "text": POSITIVE}, "Positive prompt (Z-Image)"),
        "25": ("CLIPTextEncode", {"clip": ["22", 0], "text": ""}, "Negative prompt (Z-Image, unused at CFG 1)"),
        "26": ("VAEEncode", {"pixels": ["20", 0], "vae": ["23", 0]}, None),
        "27": ("KSampler", {"model": ["21", 0], "positive": ["24", 0], "negative": ["25", 0],
                            "latent_image": ["26", 0], "seed": 0, "steps": 8, "cfg": 1.0, "sampler_name": "euler",
                            "scheduler": "simple", "denoise": 0.35}, None),
        "28": ("VAEDecode", {"samples": ["27", 0], "vae": ["23", 0]}, None),
        "29": ("PreviewImage", {"images": ["28", 0]}, "Reference sheet (Z-Image)"),
    })  # fmt: skip
    graph.update(
        family_stage2(["21", 0], ["24", 0], ["25", 0], "taef1", 1.0, None, ["28", 0], "flashtex/texture")
    )
    return graph


FAMILY_NOTE = """## FlashTex on {family}

{what}

1. {mesh}
2. Prompt in **Positive prompt**; queue.

{result}

{settings}
{models}
{missing}

**Sizes, time and memory:** the views are 1024^2 (a 2048^2 sheet) and stage 2 fits and distils at 1024^2. GPU memory and time of this graph are **not measured** (no GPU with the real weights has run it); the model files above total {total}. Every node of it runs end to end in the pack's tests on random-weight stand-ins of these files (`python scripts/stand_in_models.py MODELS_DIR` writes them), which tests the wiring, not the pictures.

{sds}
"""

FAMILY_TEXT = {
    "flashtex_sdxl": (
        "SDXL",
        "SDXL paints the four views on RenderLightCondition's depth sheet, held by Stability's depth control-LoRA; SDS from the same SDXL with the control re-rendered per view (albedo: a depth control judges geometry, not light, so lighting can end up in the albedo). Any SDXL fine-tune works in **Load Checkpoint**.",
        "SDS: CFG 50, TAESDXL as the encoder.",
    ),
    "flashtex_sd35": (
        "SD3.5 Large",
        "SD3.5 Large paints the depth sheet with Stability's SD3.5 depth ControlNet (it encodes the depth image through the VAE, so LightControlNetApply gets the checkpoint's VAE); SDS from the same model, a rectified flow (albedo variant).",
        "SDS: CFG 50, TAESD3 as the encoder; the noise level is matched to SD1.5's in signal-to-noise (docs/design.md).",
    ),
    "flashtex_flux": (
        "FLUX.1 [dev]",
        "FLUX.1 [dev] paints the depth sheet held by XLabs' depth ControlNet (ControlNetLoader reads it); FLUX.1 [dev] is guidance-distilled, so **FluxGuidance** (3.5) sets the guidance, the KSampler's CFG is 1 and the negative prompt is not used. SDS from the same model with the ControlNet re-rendered per view (albedo variant).",
        "SDS: CFG 1 with the conditioning's Flux guidance, TAEF1 as the encoder.",
    ),
    "flashtex_zimage_refine": (
        "Z-Image Turbo (refining LightControlNet's sheet)",
        "Core ComfyUI 0.3.75 has no depth or structure control for Z-Image, so this graph takes the relightable route: LightControlNet on SD1.5 paints the evenly lit 2x2 sheet (4 x 512^2, held by the mesh's light conditioning), **ImageScale** takes it to 2048^2 and Z-Image Turbo repaints it at denoise 0.35 (8 steps, CFG 1), which keeps the geometry and the even light stage 1 gave while adding Z-Image's detail. SDS from Z-Image, without a ControlNet, shades its renders under the turned light (relightable). Whether the lighting survives the repaint is not measured yet (it needs the real weights).",
        "SDS: CFG 1 (Z-Image Turbo is distilled), no ControlNet, TAEF1 as the encoder (Z-Image uses FLUX.1's latents).",
    ),
}
FAMILY_MODELS = {
    "flashtex_sdxl": ("sdxl", "sdxl_depth", "taesdxl"),
    "flashtex_sd35": ("sd35", "sd35_depth", "taesd3"),
    "flashtex_flux": ("flux", "clip_l", "t5", "ae", "flux_depth", "taef1"),
    "flashtex_zimage_refine": ("sd15", "light", "zimage", "qwen3", "ae", "taef1"),
}


def family_note(name: str) -> str:
    family, what, sds = FAMILY_TEXT[name]
    keys = FAMILY_MODELS[name]
    total = sum(MODEL_FILES[FILES[k]].size_gb for k in keys)
    return FAMILY_NOTE.format(
        family=family, what=what, mesh=MESH_NOTE, result=RESULT_NOTE.format(prefix="flashtex/texture"),
        settings=SETTINGS_NOTE, models=models_note(*keys), missing=MISSING_NOTE, total=f"about {total:.0f} GB",
        sds=sds,
    )  # fmt: skip


FAMILY_GRAPHS = {
    "flashtex_sdxl": depth_family(
        {CKPT: ("CheckpointLoaderSimple", {"ckpt_name": "sd_xl_base_1.0.safetensors"}, None)},
        [CKPT, 0],
        [CKPT, 1],
        [CKPT, 2],
        "control-lora-depth-rank128.safetensors",
        "EmptyLatentImage",
        {"steps": 25, "cfg": 7.0, "sampler_name": "dpmpp_2m", "scheduler": "karras"},
        "taesdxl",
        50.0,
        0.8,
    ),
    "flashtex_sd35": depth_family(
        {CKPT: ("CheckpointLoaderSimple", {"ckpt_name": "sd3.5_large_fp8_scaled.safetensors"}, None)},
        [CKPT, 0],
        [CKPT, 1],
        [CKPT, 2],
        "sd3.5_large_controlnet_depth.safetensors",
        "EmptySD3LatentImage",
        {"steps": 28, "cfg": 4.5, "sampler_name": "euler", "scheduler": "sgm_uniform"},
        "taesd3",
        50.0,
        0.8,
        control_vae=True,
    ),
    "flashtex_flux": depth_family(
        {
            CKPT: ("UNETLoader", {"unet_name": "flux1-dev.safetensors"}, None),
            "21": (
                "DualCLIPLoader",
                {
                    "clip_name1": "clip_l.safetensors",
                    "clip_name2": "t5xxl_fp8_e4m3fn_scaled.safetensors",
                    "type": "flux",
                },
                None,
            ),
            "22": ("VAELoader", {"vae_name": "ae.safetensors"}, None),
        },  # fmt: skip
        [CKPT, 0],
        ["21", 0],
        ["22", 0],
        "flux-depth-controlnet-v3.safetensors",
        "EmptySD3LatentImage",
        {"steps": 20, "cfg": 1.0, "sampler_name": "euler", "scheduler": "simple"},
        "taef1",
        1.0,
        0.7,
        flux_guidance=3.5,
    ),
    "flashtex_zimage_refine": zimage_refine(),
}

WORKFLOWS = {
    "flashtex_relightable": (
        text_to_texture("v1-5-pruned-emaonly.safetensors", "lightcontrolnet.safetensors", depth=False),
        text_note(RELIGHTABLE_NOTE, "sd15", "light", "taesd"),
    ),
    "flashtex_depth": (
        text_to_texture("v1-5-pruned-emaonly.safetensors", "control_v11f1p_sd15_depth.pth", depth=True),
        text_note(DEPTH_NOTE, "sd15", "depth", "taesd"),
    ),
    "flashtex_dreamshaper": (
        text_to_texture("DreamShaper_8_pruned.safetensors", "lightcontrolnet.safetensors", depth=False),
        text_note(DREAMSHAPER_NOTE, "dreamshaper", "light", "taesd"),
    ),
    "flashtex_reference_images": (
        {
            "1": ("FlashTexLoadMesh", {"mesh_file": "built-in: vase"}, None),
            "2": (
                "FlashTexProceduralTexture",
                {"pattern": "stripes", "frequency": 5.0, "roughness": 0.35, "metallic": 0.0},
                "Sample material",
            ),
            "3": ("FlashTexViews", {}, None),
            "4": ("FlashTexEnvironmentLight", {}, None),
            "5": (
                "FlashTexRenderViews",
                {"mesh": ["1", 0], "texture": ["2", 0], "views": ["3", 0], "light": ["4", 0]},
                "Sample reference views",
            ),
            "6": (
                "FlashTexLoadReferenceViews",
                {"mesh": ["1", 0], "sample_views": ["5", 0], "views": ["3", 0]},
                "Your reference views",
            ),
            "8": ("FlashTexHashGridTexture", {"ranges": "gltf"}, None),
            "9": (
                "FlashTexStage2Settings",
                {"occlusion": True, "jitter_deg": 0.0, "lambda_parts": 100.0},
                None,
            ),
            "10": (
                "FlashTexSDSOptimizeV2",
                {
                    "mesh": ["1", 0],
                    "texture": ["8", 0],
                    "reference_views": ["6", 0],
                    "reference_masks": ["6", 1],
                    "views": ["6", 2],
                    "light": ["4", 0],
                    "settings": ["9", 0],
                },
                None,
            ),
            **result_nodes("11", ["10", 1], ["10", 0], "flashtex/reference", ["4", 0]),
        },
        REFERENCE_NOTE.format(
            mesh=MESH_NOTE, result=RESULT_NOTE.format(prefix="flashtex/reference"), **CPU_TIMES
        ),
    ),
    **{name: (graph, family_note(name)) for name, graph in FAMILY_GRAPHS.items()},
    "flashtex_relight_preview": (
        {
            "1": ("FlashTexLoadMesh", {"mesh_file": "built-in: textured vase"}, None),
            "2": ("FlashTexMeshMaterial", {"mesh": ["1", 0]}, None),
            "3": ("FlashTexEnvironmentLight", {}, None),
            "4": (
                "FlashTexRenderTurntable",
                {"baked": ["2", 0], "light": ["3", 0], "orbit": "light"},
                None,
            ),
            "5": (
                "SaveAnimatedWEBP",
                {
                    "images": ["4", 0],
                    "filename_prefix": "flashtex/relight_preview",
                    "fps": 12.0,
                    "lossless": False,
                    "quality": 90,
                },
                None,
            ),
        },
        RELIGHT_NOTE.format(**CPU_TIMES),
    ),
}


def model_properties(cls: str, given: dict) -> list[dict]:
    """ComfyUI's ``properties.models`` of a loader node: what the frontend's missing-models dialog
    offers to download (name as the widget holds it, URL, models/ folder)."""
    out = []
    for (loader, name), _folder in LOADER_FOLDERS.items():
        if loader != cls or not isinstance(given.get(name), str):
            continue
        m = MODEL_FILES.get(given[name].lower())
        if m is None:
            continue
        names = m.save_as or m.files
        # The frontend offers downloads of .safetensors / .sft files only (it refuses others with
        # an error in the dialog); the note's table names the rest.
        out += [
            {"name": n, "url": u, "directory": m.folder}
            for n, u in zip(names, m.urls(), strict=True)
            if n.endswith((".safetensors", ".sft"))
        ]
    return out


def default_value(inp) -> object:
    if "default" in inp.opts:
        return inp.opts["default"]
    if inp.choices:
        return inp.choices[0]
    return {"INT": 0, "FLOAT": 0.0, "BOOLEAN": False, "STRING": ""}.get(inp.type, None)


def full_inputs(info: dict, given: dict) -> dict:
    """Every widget input (given or the default) plus the given links, in the node's order."""
    out = {}
    for name, inp in node_inputs(info).items():
        if name in given:
            out[name] = given[name]
        elif inp.is_widget:
            out[name] = default_value(inp)
    unknown = set(given) - set(out)
    if unknown:
        raise ValueError(f"{info['name']}: no inputs {sorted(unknown)}")
    return out


def depths(graph: dict) -> dict[str, int]:
    """Column of each node: one more than its deepest source."""
    memo: dict[str, int] = {}

    def depth(nid: str) -> int:
        if nid not in memo:
            sources = [v[0] for v in graph[nid][1].values() if isinstance(v, list)]
            memo[nid] = 1 + max((depth(s) for s in sources), default=-1)
        return memo[nid]

    return {nid: depth(nid) for nid in graph}


def build(graph: dict, note: str, object_info: dict) -> tuple[dict, dict]:
    """(UI workflow, API workflow) of one graph description."""
    api: dict = {}
    for nid, (cls, given, title) in graph.items():
        info = object_info[cls]
        # An extension's own widget (Preview3D's viewer) goes into the prompt too, as "" (the
        # frontend's export does the same; the server ignores it).
        extra = {ws.input.name: "" for ws in widget_slots(info) if ws.kind == "extra"}
        api[nid] = {
            "class_type": cls,
            "inputs": {**full_inputs(info, given), **extra},
            "_meta": {"title": title or info.get("display_name") or cls},
        }
    col = depths(graph)
    order = sorted(graph, key=lambda n: (col[n], int(n)))
    rows: dict[int, float] = defaultdict(float)
    links: list = []
    out_links: dict[tuple[str, int], list[int]] = defaultdict(list)
    nodes = []
    for index, nid in enumerate(order):
        cls, _, title = graph[nid]
        info = object_info[cls]
        inputs = node_inputs(info)
        sockets = [(n, i.type) for n, i in inputs.items() if not i.is_widget]
        sockets += list(extra_sockets(info).items())
        sockets += [(n, i.type) for n, i in inputs.items() if i.is_widget]
        ui_inputs = []
        for slot, (name, typ) in enumerate(sockets):
            entry = {"localized_name": name, "name": name, "type": typ, "link": None}
            if name in inputs and inputs[name].is_widget:
                entry["widget"] = {"name": name}
            value = api[nid]["inputs"].get(name)
            if isinstance(value, list):
                src, src_slot = value
                link_id = len(links) + 1
                link_type = output_types(object_info[graph[src][0]])[src_slot]
                links.append([link_id, int(src), src_slot, int(nid), slot, link_type])
                out_links[(src, src_slot)].append(link_id)
                entry["link"] = link_id
            ui_inputs.append(entry)
        values = []
        for ws in widget_slots(info):
            if ws.kind == "value":
                value = api[nid]["inputs"][ws.input.name]
                values.append(default_value(ws.input) if isinstance(value, list) else value)  # linked
            elif ws.kind == "control":
                values.append("fixed")
            elif ws.kind == "filter":
                values.append("")
            elif ws.kind == "upload":
                values.append("image")
            elif ws.kind == "extra":
                values.append("")  # an extension's own widget (Preview3D's viewer): as the frontend saves it
        buttons = 1 if cls in UPLOAD_BUTTONS else 0
        height = 46 + 24 * (len(values) + buttons + sum(1 for s in ui_inputs if "widget" not in s))
        found = model_properties(cls, graph[nid][1])
        models = {"models": found} if found else {}
        node = {
            "id": int(nid),
            "type": cls,
            "pos": [460 + 380 * col[nid], 80 + rows[col[nid]]],
            "size": VIEWER_SIZE if cls == "Preview3D" else [340, height],
            "flags": {},
            "order": index + 1,
            "mode": 0,
            "inputs": ui_inputs,
            "outputs": [],
            "properties": {"Node name for S&R": cls, **models},
            "widgets_values": values,
        }
        if title:
            node["title"] = title
        rows[col[nid]] += node["size"][1] + 60
        nodes.append(node)
    for node in nodes:
        info = object_info[node["type"]]
        names = info.get("output_name") or info.get("output")
        for slot, typ in enumerate(output_types(info)):
            got = out_links.get((str(node["id"]), slot))
            node["outputs"].append(
                {"localized_name": names[slot], "name": names[slot], "type": typ, "links": got or None}
            )
    note_id = max(int(n) for n in graph) + 1
    nodes.insert(
        0,
        {
            "id": note_id,
            "type": "MarkdownNote",
            "pos": [40, 80],
            "size": [380, 620],
            "flags": {},
            "order": 0,
            "mode": 0,
            "inputs": [],
            "outputs": [],
            "properties": {},
            "title": "Read me",
            "widgets_values": [note.strip()],
        },
    )
    ui = {
        "last_node_id": note_id,
        "last_link_id": len(links),
        "nodes": nodes,
        "links": links,
        "groups": [],
        "config": {},
        "extra": {},
        "version": 0.4,
    }
    return ui, api


def write(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--server", help="a running ComfyUI with this pack (default: start one)")
    args = ap.parse_args()
    object_info = object_info_of(args.server)
    for name, (graph, note) in WORKFLOWS.items():
        ui, api = build(graph, note, object_info)
        write(REPO / "workflows" / f"{name}.json", ui)
        write(REPO / "workflows" / "api" / f"{name}.json", api)
        print(f"wrote workflows/{name}.json and workflows/api/{name}.json")


if __name__ == "__main__":
    main()
