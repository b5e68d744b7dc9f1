"""The UI workflows in the real ComfyUI frontend, in headless Chromium (tests/frontend_check.js):
they load with no missing-node dialog, no warning toast and no console error the bare page does
not log, the frontend's own API export of each equals its twin in workflows/api/, and the widget layout
tests/workflow_check.py assumes is the one the frontend builds.

Needs /usr/bin/chromium and playwright-core (scripts/setup.sh installs both). Without them the
tests skip, unless FLASHTEX_REQUIRE_BROWSER is set (CI), where they fail.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest
from workflow_check import FRONTEND_ONLY_TYPES, widget_slots

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "tests" / "frontend_check.js"
CHROMIUM = Path(os.environ.get("FLASHTEX_CHROMIUM", "/usr/bin/chromium"))
PLAYWRIGHT = REPO / ".venv" / "node" / "node_modules" / "playwright-core" / "package.json"
UI_FILES = sorted((REPO / "workflows").glob("*.json"))
BROKEN_TYPE = "NoSuchNodeXYZ"


def _browser_missing() -> str | None:
    missing = [
        str(what)
        for what, present in (
            (CHROMIUM, CHROMIUM.is_file()),
            (PLAYWRIGHT.parent, PLAYWRIGHT.is_file()),
            ("node", shutil.which("node") is not None),
        )
        if not present
    ]
    return ", ".join(missing) or None


@pytest.fixture(scope="module")
def frontend(comfy) -> dict:
    """One browser session over all UI workflows (and the negative control)."""
    missing = _browser_missing()
    if missing:
        if os.environ.get("FLASHTEX_REQUIRE_BROWSER"):
            pytest.fail(f"FLASHTEX_REQUIRE_BROWSER is set but {missing} is missing; run scripts/setup.sh")
        pytest.skip(f"no headless browser: {missing} missing (scripts/setup.sh installs them)")
    assert UI_FILES, "no UI workflows in workflows/"
    _provide_images(comfy)
    types = {n["type"] for p in UI_FILES for n in json.loads(p.read_text())["nodes"]}
    types |= {t for t in comfy.object_info() if t.startswith("FlashTex")}
    cmd = ["node", str(SCRIPT), "--url", comfy.url, "--widgets", ",".join(sorted(types))]
    # Its own process group: on a timeout the browser it started goes down with it.
    with subprocess.Popen(
        [*cmd, *map(str, UI_FILES)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        start_new_session=True,
    ) as proc:
        try:
            stdout, stderr = proc.communicate(timeout=180)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            stdout, stderr = proc.communicate()
            pytest.fail(f"frontend_check.js ran over 180 s:\n{stderr[-3000:]}")
    lines = stdout.strip().splitlines()
    assert lines, f"frontend_check.js printed nothing (rc {proc.returncode}):\n{stderr[-3000:]}"
    result = json.loads(lines[-1])
    assert "fatal" not in result, f"frontend_check.js failed: {result['fatal']}\n{stderr[-3000:]}"
    assert proc.returncode == 0, stderr[-3000:]
    return result


def _provide_images(comfy) -> None:
    """The images the workflows' LoadImage nodes name, as the artist would have them in input/
    (the node's preview asks the server for its file)."""
    from PIL import Image

    for path in UI_FILES:
        for n in json.loads(path.read_text())["nodes"]:
            if n["type"] == "LoadImage":
                target = comfy.input_dir / n["widgets_values"][0]
                target.parent.mkdir(parents=True, exist_ok=True)
                Image.new("RGB", (64, 64), (128, 100, 80)).save(target)


def _by_file(frontend: dict) -> dict[str, dict]:
    return {Path(w["file"]).name: w for w in frontend["workflows"]}


def test_bare_page_loads(frontend):
    base = frontend["baseline"]
    assert base["dialogs_closed"], f"could not close the first-visit dialogs: {base['dialogs_on_load']}"
    assert base["default_graph_error"] is None, base["default_graph_error"]
    assert not [e for e in base["errors"] if e["kind"] == "pageerror"], base["errors"]


def test_missing_node_dialog_is_detected(frontend):
    """Negative control: a workflow with an unknown node type must be caught."""
    neg = frontend["negative_control"]
    assert neg["missing_nodes_dialog"], "loading a NoSuchNodeXYZ node showed no missing-node dialog"
    assert BROKEN_TYPE in neg["missing_nodes_dialog"]["items"], neg["missing_nodes_dialog"]
    assert BROKEN_TYPE in neg["unregistered"], neg["unregistered"]
    assert neg["dialog_closed"]


def test_warning_toasts_are_detected(frontend):
    """Negative control: a workflow without "version" fails the frontend's schema check."""
    toasts = frontend["toast_control"]["toasts"]
    assert any(t["severity"] == "warn" and "version" in t["text"] for t in toasts), toasts


@pytest.mark.parametrize("path", UI_FILES, ids=lambda p: p.name)
def test_ui_workflow_loads_cleanly(frontend, path):
    r = _by_file(frontend)[path.name]
    assert r["load_error"] is None, r["load_error"]
    assert r["missing_nodes_dialog"] is None, r["missing_nodes_dialog"]
    assert not r["unregistered"], f"nodes the frontend could not make: {r['unregistered']}"
    # A workflow that loads model files opens the frontend's missing-models dialog (this server has
    # none), listing what its loaders' ``properties.models`` offer; any other dialog is a fault.
    nodes = json.loads(path.read_text())["nodes"]
    models = [m["name"] for n in nodes for m in n["properties"].get("models", [])]
    others = [d for d in r["other_dialogs"] if not (models and d.startswith("Missing Models"))]
    assert not others, others
    for name in models:
        assert any(name[:20] in d for d in r["other_dialogs"]), (name, r["other_dialogs"])
    bad_toasts = [t for t in r["toasts"] if t["severity"] in ("warn", "error", "unknown")]
    assert not bad_toasts, bad_toasts
    # The missing-models dialog asks each download's size from its URL, which this offline
    # server's CSP (and the test's network) refuses: those errors are the dialog's, expected here.
    urls = [m["url"] for n in nodes for m in n["properties"].get("models", [])]
    new_errors = [
        e
        for e in r["new_errors"]
        if not (any(u in e["text"] for u in urls) or e["text"].startswith("Error fetching file size"))
    ]
    assert not new_errors, "console errors beyond the bare page's:\n" + "\n".join(
        e["text"][:500] for e in new_errors
    )
    data = json.loads(path.read_text())
    assert r["node_count"] == len(data["nodes"])
    assert r["link_count"] == len(data["links"])


@pytest.mark.parametrize("path", UI_FILES, ids=lambda p: p.name)
def test_frontend_export_equals_api_workflow(frontend, path):
    """graphToPrompt (the frontend's "Export (API)") of the UI workflow is its twin in workflows/api/."""
    r = _by_file(frontend)[path.name]
    assert r["prompt_error"] is None, r["prompt_error"]
    api = json.loads((path.parent / "api" / path.name).read_text())
    want = {k: {"class_type": v["class_type"], "inputs": v["inputs"]} for k, v in api.items()}
    got = {k: {"class_type": v["class_type"], "inputs": v["inputs"]} for k, v in r["prompt"].items()}
    assert got == want


def test_widget_layouts_match_the_frontend(frontend, comfy):
    """workflow_check's model of widgets_values (order, control_after_generate, upload buttons,
    extension widgets) against the widgets the frontend makes, for every node type the workflows
    use and every pack node."""
    info = comfy.object_info()
    wrong = {}
    for node_type, widgets in frontend["widgets"].items():
        if node_type in FRONTEND_ONLY_TYPES:
            continue
        assert isinstance(widgets, list), f"{node_type}: {widgets}"
        got = [w["name"] for w in widgets if w["serialize"]]
        slots = widget_slots(info[node_type])
        named = [(s.input.name if s.kind == "value" else None) for s in slots]
        if len(got) != len(slots) or any(n is not None and n != g for n, g in zip(named, got, strict=True)):
            wrong[node_type] = {
                "frontend": got,
                "workflow_check": [s.input.name + ":" + s.kind for s in slots],
            }
    assert not wrong, json.dumps(wrong, indent=1)


UPLOAD_SCRIPT = REPO / "tests" / "frontend_upload.js"
NEW_FRONTEND = REPO / ".venv" / "frontends" / "1.62.3" / "comfyui_frontend_package" / "static"
# Smaller sizes for 2 CPU cores: the run checks the path from click to viewer, not the texture.
FAST = {
    "FlashTexSDSOptimizeV2": {"iterations": 10, "resolution": 64},
    "FlashTexBakeUV": {"resolution": 512},
    "FlashTexRenderTurntable": {"frames": 2, "size": 64},
    "FlashTexRenderViews": {"tile_size": 64},
    "FlashTexHashGridTexture": {"levels": 4, "log2_table_size": 12, "hidden": 16},
}


@pytest.fixture(scope="module", params=["1.32.9", "1.62.3"], ids=["frontend-1.32.9", "frontend-1.62.3"])
def upload_server(request, comfy, tmp_path_factory):
    """The server with the frontend ComfyUI 0.3.75 ships, and one with the newest on PyPI."""
    if request.param == "1.32.9":
        yield comfy
        return
    if not (NEW_FRONTEND / "index.html").is_file():
        pytest.fail(f"no frontend {request.param} at {NEW_FRONTEND}; run scripts/setup.sh")
    from comfy_server import ComfyServer

    server = ComfyServer(
        tmp_path_factory.mktemp("comfy_new_frontend"), extra_args=("--front-end-root", str(NEW_FRONTEND))
    )
    server.start()
    try:
        yield server
    finally:
        server.stop()


def test_upload_button_to_the_glb_in_preview3d(upload_server, tmp_path):
    """The reference-images workflow as an artist first meets it: click LoadMesh's upload button,
    pick a mesh in the file chooser, drop another on the canvas, queue, and the GLB shows in
    Preview3D's viewer."""
    missing = _browser_missing()
    if missing:
        if os.environ.get("FLASHTEX_REQUIRE_BROWSER"):
            pytest.fail(f"FLASHTEX_REQUIRE_BROWSER is set but {missing} is missing; run scripts/setup.sh")
        pytest.skip(f"no headless browser: {missing} missing")
    import numpy as np
    import trimesh
    from PIL import Image

    mesh = tmp_path / f"artist_{tmp_path.name[-6:]}.glb"
    trimesh.creation.icosphere(subdivisions=2).export(mesh)
    target = upload_server.input_dir / "3d" / mesh.name
    assert not target.exists()  # the "before": nothing there until the upload
    out = tmp_path / "shots"
    cmd = ["node", str(UPLOAD_SCRIPT), "--url", upload_server.url, "--out", str(out), "--mesh", str(mesh)]
    dropped = f"dropped_{tmp_path.name[-6:]}.glb"
    workflow = REPO / "workflows" / "flashtex_reference_images.json"
    cmd += ["--workflow", str(workflow), "--set", json.dumps(FAST), "--drop", dropped]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=500, cwd=REPO, check=False)
    lines = run.stdout.strip().splitlines()
    assert lines, run.stderr[-3000:]
    result = json.loads(lines[-1])
    assert "fatal" not in result, result["fatal"] + run.stderr[-2000:]
    assert ".glb" in result["chooser_accepts"] and ".gltf" in result["chooser_accepts"]
    assert result["widget_value"] == f"3d/{mesh.name}"
    assert target.read_bytes() == mesh.read_bytes()
    # The drop: a second LoadMesh node, holding the dropped file, which is now in input/3d.
    assert result["dropped"] == {"before": 1, "after": 2, "value": f"3d/{dropped}"}, result["dropped"]
    assert (upload_server.input_dir / "3d" / dropped).read_bytes() == mesh.read_bytes()
    assert result["prompt"]["status"]["status_str"] == "success", result["prompt"]
    assert not result["page_errors"], result["page_errors"]
    # The viewer: empty before the run, the GLB drawn after it (a part of it changed, not noise).
    before, after = (
        np.asarray(Image.open(out / f"viewer_{k}.png").convert("L"), float) for k in ("before", "after")
    )
    changed = float((np.abs(after - before) > 30).mean())
    assert changed > 0.05, f"Preview3D looks the same after the run ({changed:.1%} of it changed)"


def test_an_asset_zip_through_the_upload_button_unpacks_and_selects_its_mesh(upload_server, tmp_path):
    """A glTF download as artists get it (scene.gltf, scene.bin and a texture in one zip), picked
    in LoadMesh's file chooser: unpacked into one folder under input/3d, its mesh selected."""
    missing = _browser_missing()
    if missing:
        if os.environ.get("FLASHTEX_REQUIRE_BROWSER"):
            pytest.fail(f"FLASHTEX_REQUIRE_BROWSER is set but {missing} is missing; run scripts/setup.sh")
        pytest.skip(f"no headless browser: {missing} missing")
    import hashlib

    from mesh_corpus import write_gltf_zip

    archive = write_gltf_zip(tmp_path, f"chair_{tmp_path.name[-6:]}.zip")
    folder = f"{archive.stem}_{hashlib.sha256(archive.read_bytes()).hexdigest()[:8]}"
    unpacked = upload_server.input_dir / "3d" / folder
    assert not unpacked.exists()  # the "before"
    cmd = ["node", str(UPLOAD_SCRIPT), "--url", upload_server.url, "--out", str(tmp_path / "shots")]
    cmd += ["--mesh", str(archive), "--workflow", str(REPO / "workflows" / "flashtex_reference_images.json")]
    cmd += ["--upload-only", "--expect", f"{folder}/chair/scene.gltf"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=REPO, check=False)
    lines = run.stdout.strip().splitlines()
    assert lines, run.stderr[-3000:]
    result = json.loads(lines[-1])
    assert "fatal" not in result, result["fatal"] + run.stderr[-2000:]
    assert ".zip" in result["chooser_accepts"]
    assert result["widget_value"] == f"3d/{folder}/chair/scene.gltf"
    assert sorted(p.name for p in unpacked.rglob("*") if p.is_file()) == [
        ".flashtex-zip",
        "base.png",
        "scene.bin",
        "scene.gltf",
    ]
    assert not list((upload_server.input_dir / "3d").glob(".flashtex-*"))  # no spool or half folder left
