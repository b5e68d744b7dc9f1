"""The example workflows in workflows/: valid against the real server's /object_info, UI and API
files in pairs that agree, and the API ones that need no model files run to the end.

Naming: ``workflows/<name>.json`` is the UI (litegraph) workflow an artist opens,
``workflows/<name>_api.json`` the same graph in API format (what "Export (API)" writes).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import requests
from comfy_server import PACK_LINK_NAME
from meshes import write_painted_box
from workflow_check import (
    FRONTEND_ONLY_TYPES,
    NOTE_TYPES,
    check_api_workflow,
    check_ui_workflow,
    compare_ui_api,
    is_api_workflow,
    is_ui_workflow,
    needed_files,
    node_inputs,
)

WORKFLOWS = Path(__file__).resolve().parents[1] / "workflows"
FILES = sorted(WORKFLOWS.glob("*.json"))
API_FILES = [p for p in FILES if p.stem.endswith("_api")]
UI_FILES = [p for p in FILES if not p.stem.endswith("_api")]
# The pair the checker's own tests plant defects in.
REFERENCE = WORKFLOWS / "flashtex_relight_preview"

# Loaders of model files (checkpoints, ControlNets, ...): a workflow with one needs models the test
# server does not have; the run with tiny models lives elsewhere.
MODEL_LOADERS = frozenset(
    {
        "CheckpointLoaderSimple",
        "CheckpointLoader",
        "ControlNetLoader",
        "DiffControlNetLoader",
        "UNETLoader",
        "VAELoader",
        "CLIPLoader",
        "DualCLIPLoader",
        "LoraLoader",
        "LoraLoaderModelOnly",
        "CLIPVisionLoader",
        "UpscaleModelLoader",
    }
)

# Smaller settings for running on 2 CPU cores: the run checks the wiring, not the quality. Only
# inputs the workflow sets as values are changed (links stay).
FAST_INPUTS: dict[str, dict] = {
    "FlashTexHashGridTexture": {"levels": 4, "log2_table_size": 12, "hidden": 16, "init_steps": 5},
    "FlashTexRenderTurntable": {"frames": 2, "size": 64},
    "FlashTexRenderLightCondition": {"tile_size": 64},
    "FlashTexBakeUV": {"resolution": 512},
    "FlashTexSDSOptimize": {"iterations": 2, "resolution": 64},
    "SaveAnimatedWEBP": {"method": "fastest"},
}


def _id(path: Path) -> str:
    return path.name


def load(path: Path) -> dict:
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def object_info(comfy) -> dict:
    return comfy.object_info()


def test_workflows_folder_has_workflows():
    """An empty workflows/ folder is a defect: the pack ships example workflows."""
    assert FILES, f"no workflow files in {WORKFLOWS}"
    assert UI_FILES and API_FILES, f"expected UI and API workflows in {WORKFLOWS}: {[p.name for p in FILES]}"


@pytest.mark.parametrize("path", FILES, ids=_id)
def test_workflow_format_matches_its_name(path):
    data = load(path)
    if path.stem.endswith("_api"):
        assert is_api_workflow(data), f"{path.name}: *_api.json must be an API-format workflow"
    else:
        assert is_ui_workflow(data), f"{path.name}: must be a UI (litegraph) workflow; API ones end in _api"
        assert data.get("version") == 0.4, f"{path.name}: litegraph schema version {data.get('version')}"


@pytest.mark.parametrize("path", FILES, ids=_id)
def test_workflow_is_valid_for_the_server(path, object_info):
    data = load(path)
    check = check_api_workflow if is_api_workflow(data) else check_ui_workflow
    # File pickers may name files the artist brings (their mesh, checkpoint): listed, not errors.
    problems = check(data, object_info, artist_files=True)
    assert not problems, f"{path.name}:\n" + "\n".join(problems)


@pytest.mark.parametrize("path", UI_FILES, ids=_id)
def test_ui_workflow_has_a_matching_api_workflow(path, object_info):
    api_path = path.with_name(f"{path.stem}_api.json")
    assert api_path.is_file(), f"{path.name} has no API twin {api_path.name}"
    problems = compare_ui_api(load(path), load(api_path), object_info)
    assert not problems, f"{path.name} vs {api_path.name}:\n" + "\n".join(problems)


def test_ui_workflows_are_offered_as_templates(comfy):
    """ComfyUI serves a pack's workflows/ folder in the template browser (GET /workflow_templates);
    artists open the UI workflows from there. (The *_api.json files are listed too.)"""
    listed = requests.get(comfy.url + "/api/workflow_templates", timeout=30).json().get(PACK_LINK_NAME, [])
    missing = [p.stem for p in UI_FILES if p.stem not in listed]
    assert not missing, f"not in the template browser: {missing}; listed: {listed}"


def test_ui_api_comparison_reports_differences(object_info):
    ui = load(REFERENCE.with_suffix(".json"))
    api = load(REFERENCE.with_name(REFERENCE.name + "_api.json"))
    api["4"]["inputs"]["frames"] = 12
    api["4"]["inputs"]["light"] = ["1", 0]
    del api["5"]
    problems = compare_ui_api(ui, api, object_info)
    assert any("'frames': UI 24, API 12" in p for p in problems), problems
    assert any("'light': UI ['3', 0], API ['1', 0]" in p for p in problems), problems
    assert any(
        "node 5 (SaveAnimatedWEBP) is in the UI workflow but not in the API one" in p for p in problems
    )


@pytest.mark.parametrize("path", API_FILES, ids=_id)
def test_api_workflow_has_a_ui_workflow(path):
    ui_path = path.with_name(path.name.removesuffix("_api.json") + ".json")
    assert ui_path.is_file(), f"{path.name} has no UI twin {ui_path.name}"


@pytest.mark.parametrize("path", UI_FILES, ids=_id)
def test_ui_workflow_notes_name_the_files_to_provide(path, object_info):
    """Each file the artist must bring is named in a Note/MarkdownNote (by node, input or file)."""
    data = load(path)
    notes = " ".join(
        str(v) for n in data["nodes"] if n.get("type") in NOTE_TYPES for v in (n.get("widgets_values") or [])
    ).lower()
    for need in needed_files(data, object_info):
        names = {
            need.class_type,
            object_info[need.class_type].get("display_name", ""),
            need.input,
            str(need.value),
        }
        assert any(n and n.lower() in notes for n in names), (
            f"{path.name}: node {need.node_id} ({need.class_type}) needs the file {need.value!r} "
            f"({need.input}); explain it in a Note"
        )


def _model_loaders(graph: dict, object_info: dict) -> list[str]:
    found = {n["class_type"] for n in graph.values() if n["class_type"] in MODEL_LOADERS}
    for need in needed_files(graph, object_info):
        inp = node_inputs(object_info[need.class_type])[need.input]
        if not any(inp.opts.get(f) for f in ("image_upload", "video_upload", "file_upload")):
            found.add(need.class_type)  # a models/ folder file, not an upload
    return sorted(found)


@pytest.fixture(scope="module")
def test_files(comfy, tmp_path_factory) -> dict[tuple[str, str], str]:
    """Uploaded stand-ins for the files artists bring, by (class_type, input)."""
    folder = tmp_path_factory.mktemp("workflow_files")
    mesh = comfy.upload(write_painted_box(folder / "workflow_mesh.glb"))
    return {("FlashTexLoadMesh", "mesh_file"): mesh}


@pytest.mark.parametrize("path", API_FILES, ids=_id)
def test_api_workflow_runs(path, comfy, object_info, test_files):
    graph = load(path)
    loaders = _model_loaders(graph, object_info)
    if loaders:
        pytest.skip(f"{path.name} needs model files ({', '.join(loaders)}); not run on the bare test server")
    for need in needed_files(graph, object_info):
        key = (need.class_type, need.input)
        assert key in test_files, f"{path.name}: no test file for {key}; add one to the test_files fixture"
        graph[need.node_id]["inputs"][need.input] = test_files[key]
    for node in graph.values():
        for name, value in FAST_INPUTS.get(node["class_type"], {}).items():
            if name in node["inputs"] and not isinstance(node["inputs"][name], list):
                node["inputs"][name] = value
    result = comfy.run(graph, timeout_s=300)
    assert result.ok, f"{path.name}: {result.error_text()}\n{comfy.log_tail(30)}"
    outputs = [
        k
        for k, n in graph.items()
        if object_info[n["class_type"]].get("output_node") and n["class_type"] not in FRONTEND_ONLY_TYPES
    ]
    missing = [k for k in outputs if not result.outputs.get(k)]
    assert not missing, f"{path.name}: output nodes {missing} showed nothing: {result.outputs}"


# The checks must be able to fail: defects planted in the relight preview pair, each with the
# words its report must contain.


def _ui_node(ui: dict, node_type: str) -> dict:
    return next(n for n in ui["nodes"] if n["type"] == node_type)


def _plant_api(graph: dict, defect: str) -> None:
    inputs = {n["class_type"]: n["inputs"] for n in graph.values()}
    if defect == "unknown node":
        graph["9"] = {"class_type": "NoSuchNodeXYZ", "inputs": {}}
    elif defect == "combo":
        inputs["FlashTexRenderTurntable"]["orbit"] = "sideways"
    elif defect == "range":
        inputs["FlashTexRenderTurntable"]["frames"] = 0
    elif defect == "type":
        inputs["SaveAnimatedWEBP"]["lossless"] = "yes"
    elif defect == "missing":
        del inputs["FlashTexEnvironmentLight"]["intensity"]
    elif defect == "unknown input":
        inputs["FlashTexEnvironmentLight"]["brightness"] = 2.0
    elif defect == "link type":
        inputs["FlashTexRenderTurntable"]["light"] = ["1", 0]
    elif defect == "link slot":
        inputs["FlashTexRenderTurntable"]["light"] = ["3", 1]


API_DEFECTS = {
    "unknown node": "unknown node type",
    "combo": "'sideways' is not one of",
    "range": "below the minimum",
    "type": "is not a boolean",
    "missing": "required input 'intensity' is missing",
    "unknown input": "unknown input 'brightness'",
    "link type": "takes FLASHTEX_LIGHT but node 1",
    "link slot": "has no output 1",
}


@pytest.mark.parametrize("defect", sorted(API_DEFECTS))
def test_api_check_reports_planted_defects(defect, object_info):
    graph = load(REFERENCE.with_name(REFERENCE.name + "_api.json"))
    assert not check_api_workflow(graph, object_info, artist_files=True)
    _plant_api(graph, defect)
    problems = check_api_workflow(graph, object_info, artist_files=True)
    assert any(API_DEFECTS[defect] in p for p in problems), problems


def _plant_ui(ui: dict, defect: str) -> None:
    grid = _ui_node(ui, "FlashTexHashGridTexture")
    if defect == "no control value":
        grid["widgets_values"].remove("fixed")  # a seed widget without its control_after_generate
    elif defect == "bad control value":
        grid["widgets_values"][grid["widgets_values"].index("fixed")] = 0
    elif defect == "unknown node":
        _ui_node(ui, "FlashTexLoadMesh")["type"] = "NoSuchNodeXYZ"
    elif defect == "link type":
        ui["links"][0][5] = "IMAGE"
    elif defect == "dangling link":
        _ui_node(ui, "SaveAnimatedWEBP")["inputs"][0]["link"] = None
    elif defect == "combo":
        _ui_node(ui, "FlashTexRenderTurntable")["widgets_values"][0] = "sideways"
    elif defect == "file":
        pass  # checked without artist_files


UI_DEFECTS = {
    "no control value": "8 widgets_values, expected 9",
    "bad control value": "control_after_generate value after 'seed'",
    "unknown node": "unknown node type",
    "link type": "link type 'IMAGE' but the output is FLASHTEX_MESH",
    "dangling link": "node 5 input 0 has link None, not 5",
    "combo": "'sideways' is not one of",
    "file": "a file the artist must provide",
}


@pytest.mark.parametrize("defect", sorted(UI_DEFECTS))
def test_ui_check_reports_planted_defects(defect, object_info):
    ui = load(REFERENCE.with_suffix(".json"))
    assert not check_ui_workflow(ui, object_info, artist_files=True)
    _plant_ui(ui, defect)
    problems = check_ui_workflow(ui, object_info, artist_files=defect != "file")
    assert any(UI_DEFECTS[defect] in p for p in problems), problems


# Workflows the frontend itself saved (comfyui-workflow-templates, pinned in scripts/setup.sh) with
# stale entries it tolerates on load: a dangling output link id, a leftover widget value.
TEMPLATE_DEFECTS = {
    "gligen_textbox_example.json": "link 65 not in links",
    "image_omnigen2_image_edit.json": "1 widgets_values, expected 0",
}


def test_ui_check_accepts_the_frontends_own_templates(object_info):
    """The UI check's model of the frontend (widget order, control values, upload buttons, link
    bookkeeping) against real saved workflows: every template that uses only nodes this server has
    and no subgraphs passes, bar the known stale entries."""
    import importlib.util

    roots = [
        Path(spec.origin).parent / "templates"
        for name in ("image", "video", "api", "other")
        if (spec := importlib.util.find_spec(f"comfyui_workflow_templates_media_{name}")) and spec.origin
    ]
    checked, failures = 0, {}
    for path in sorted(p for root in roots for p in root.glob("*.json")):
        data = load(path)
        if not is_ui_workflow(data) or (data.get("definitions") or {}).get("subgraphs"):
            continue
        types = {n.get("type") for n in data["nodes"]}
        if any(t not in object_info and t not in FRONTEND_ONLY_TYPES for t in types):
            continue
        checked += 1
        problems = check_ui_workflow(data, object_info, artist_files=True)
        known = TEMPLATE_DEFECTS.get(path.name)
        if problems and not (known and all(known in p for p in problems)):
            failures[path.name] = problems[:5]
    assert checked >= 50, f"only {checked} templates checked in {roots}"
    assert not failures, json.dumps(failures, indent=1)
