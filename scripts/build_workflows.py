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

| file | folder | from (Hugging Face) |
|---|---|---|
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
        rows.append(f"| {names} | `{m.folder}` | `{m.repo}` |")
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
    "weights, jitters, fill, occlusion and warm-up on **Stage2Settings**."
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

No diffusion model: stage 2 fits the texture to four views you bring (renders or photos at the cameras below; generated or painted views work too, with Stage2Settings' `jitter_deg` at 1). It opens on a sample: *Sample reference views* renders a striped material on the built-in vase, and the graph recovers it.

1. {mesh}
2. **Your views:** load one 2x2 sheet in *Your reference sheet (2x2)* and connect its GridSplit's `views` to SDSOptimize's `reference_views` (in place of the sample). Tiles in the order front (azimuth 0), back (180), left raised (-75, elevation 15), right raised (75, elevation 15), camera distance 5, fov 30 deg, the object centred as FlashTex normalises it (RenderLightCondition shows the framing). Other cameras: set them in **FlashTex Views**.
3. Queue: SDSOptimize (reconstruction + smoothness), BakeUV and ExportGLB.

{result}

**Time on a CPU** (this graph as shipped, 2 cores): {ref_cpu}. GPU times are not measured yet.

Stage2Settings turns `occlusion` on here: the mesh's own shadows (contact shadows, the light a part hides from its neighbour) are modelled, so a path tracer's or a camera's shadows stay out of the albedo. Set **FlashTex EnvironmentLight** to the light the views were made under; any other lighting in them ends up in the albedo, so flat, even light works best.

`jitter_deg` is 0 here (the views are taken to be exact: renders or photos at these cameras) and `pixel_jitter` 1 fits each whole pixel. For views that do not line up exactly with the mesh (generated, painted over), set `jitter_deg` to 1.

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
    "ref_cpu": "6.5 min (391 s, one run at the shipped defaults: 400 iterations at 4 x 512^2 with occlusion, "
    "a quarter of the pixels a step on the CPU, a 2048^2 bake and a 24-frame turntable)",
    "relight_cpu": "4 s (one run: the built-in textured vase, 24 frames at 512^2)",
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
            "6": ("LoadImage", {"image": "reference_sheet.png"}, "Your reference sheet (2x2)"),
            "7": ("FlashTexGridSplit", {"image": ["6", 0]}, "Your views (connect to reference_views)"),
            "8": ("FlashTexHashGridTexture", {}, None),
            "9": (
                "FlashTexStage2Settings",
                {"occlusion": True, "jitter_deg": 0.0},
                None,
            ),
            "10": (
                "FlashTexSDSOptimizeV2",
                {
                    "mesh": ["1", 0],
                    "texture": ["8", 0],
                    "reference_views": ["5", 0],
                    "views": ["3", 0],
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
