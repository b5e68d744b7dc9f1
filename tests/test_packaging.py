"""The pack's metadata: registry fields, requirements in sync, library free of ComfyUI."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import tomllib

REPO = Path(__file__).resolve().parents[1]


def pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())


def test_requirements_txt_matches_pyproject():
    reqs = [line.strip() for line in (REPO / "requirements.txt").read_text().splitlines()]
    reqs = [r for r in reqs if r and not r.startswith("#")]
    project = pyproject()["project"]
    assert sorted(reqs) == sorted(project["dependencies"] + project["optional-dependencies"]["library"])


def test_registry_fields():
    """The Comfy Registry's pyproject rules (docs.comfy.org/registry/specifications)."""
    project = pyproject()["project"]
    name = project["name"]
    # node id: < 100 characters of letters, digits, - _ .; starts with a letter; no two special
    # characters in a row; and by the registry's advice without "comfyui" in it.
    assert re.fullmatch(r"[A-Za-z][A-Za-z0-9._-]{0,98}", name) and not re.search(r"[._-]{2}", name)
    assert "comfyui" not in name.lower()
    assert re.fullmatch(r"\d+\.\d+\.\d+", project["version"])  # SemVer X.Y.Z
    assert project["license"] == {"file": "LICENSE"}
    assert "GNU GENERAL PUBLIC LICENSE" in (REPO / "LICENSE").read_text()[:200]
    assert project["requires-python"] == ">=3.10"
    assert project["description"] and (REPO / project["readme"]).is_file()
    assert project["urls"]["Repository"].startswith("https://github.com/")
    comfy = pyproject()["tool"]["comfy"]
    assert re.fullmatch(r"[a-z0-9-]+", comfy["PublisherId"])
    assert comfy["DisplayName"] and "Icon" in comfy
    assert re.fullmatch(r">=\d+\.\d+\.\d+", comfy["requires-comfyui"])


def test_library_imports_without_comfyui():
    code = (
        "import sys, importlib, pkgutil, flashtex\n"
        "mods = [m.name for m in pkgutil.walk_packages(flashtex.__path__, 'flashtex.')]\n"
        "for m in mods: importlib.import_module(m) if not m.endswith('__main__') else None\n"
        "comfy = ('comfy', 'comfy_api', 'folder_paths', 'server')\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in comfy]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True)


def test_the_client_needs_neither_torch_nor_ray():
    """``flashtex.client`` runs on a machine with only Python: torch and Ray load only for the
    library or ``--ray``."""
    code = (
        "import sys, importlib, pkgutil, flashtex.client\n"
        "for m in pkgutil.walk_packages(flashtex.client.__path__, 'flashtex.client.'):\n"
        "    importlib.import_module(m.name)\n"
        "heavy = sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'numpy', 'ray', 'trimesh'})\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True)


def test_ray_is_an_optional_extra():
    extras = pyproject()["project"]["optional-dependencies"]
    assert any(r.startswith("ray") for r in extras["ray"])
    assert not any(r.startswith("ray") for r in pyproject()["project"]["dependencies"])


def test_readme_commands_are_what_ci_runs():
    lines = (REPO / "README.md").read_text().splitlines()
    block = lines[lines.index("```bash") + 1 : lines.index("```bash") + 3]
    setup = block[0].split("#")[0].strip()
    test = block[1].split("#")[0].strip()
    assert setup.startswith("bash scripts/setup.sh && .venv/bin/python -m flashtex demo")
    ci = (REPO / ".ci" / "run").read_text()
    assert "bash scripts/setup.sh" in ci and test in ci


def test_torch_and_embree_are_not_requirements():
    # ComfyUI brings torch; a requirement would let pip swap a user's CUDA build for PyPI's.
    names = [
        re.split(r"[<>=!~ \[;]", r, maxsplit=1)[0].lower() for r in pyproject()["project"]["dependencies"]
    ]
    assert "torch" not in names and "embreex" not in names
    extras = pyproject()["project"]["optional-dependencies"]
    assert extras["embree"] == ["embreex>=2.17"]


def _pip_would_install(requirements: list[str], tmp_path: Path) -> list[str]:
    """What ``pip install -r`` of ``requirements`` would install or change in this environment."""
    import json

    (tmp_path / "req.txt").write_text("\n".join(requirements) + "\n")
    report = tmp_path / "report.json"
    out = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--dry-run", "--no-index", "--quiet",
         "--report", str(report), "-r", str(tmp_path / "req.txt")],
        capture_output=True, text=True,
    )  # fmt: skip
    if out.returncode != 0:  # --no-index: anything not already here cannot be found
        return [line for line in out.stderr.splitlines() if "ERROR" in line] or [out.stderr]
    return [item["metadata"]["name"] for item in json.loads(report.read_text())["install"]]


def test_installing_the_requirements_changes_nothing_comfyui_has(tmp_path):
    # This venv holds the pinned torch and ComfyUI's own dependencies (scripts/setup.sh), as a
    # user's ComfyUI does: pip must find every requirement already met and install nothing.
    lines = [r.strip() for r in (REPO / "requirements.txt").read_text().splitlines()]
    requirements = [r for r in lines if r and not r.startswith("#")]
    assert _pip_would_install(requirements, tmp_path) == []
    # The check can fail: a requirement the installed torch does not meet would change it.
    assert _pip_would_install([*requirements, "torch>=99"], tmp_path) != []


def test_comfy_registry_fields_are_filled_and_read_by_comfyui():
    comfy = pyproject()["tool"]["comfy"]
    # The icon is a file the pack ships, at the address the registry shows.
    prefix = "https://raw.githubusercontent.com/flashtex/comfyui-flashtex/main/"
    assert comfy["Icon"].startswith(prefix)
    icon = REPO / comfy["Icon"][len(prefix) :]
    from PIL import Image

    with Image.open(icon) as image:
        assert image.format == "PNG" and image.width == image.height and 64 <= image.width <= 800
    tracked = subprocess.run(
        ["git", "ls-files", *comfy["includes"]], cwd=REPO, capture_output=True, text=True
    )
    for folder in comfy["includes"]:
        assert (REPO / folder).is_dir() and f"{folder}/" in tracked.stdout, folder
    # ComfyUI's own parser of custom-node pyprojects (comfy_config) reads the pack's folder.
    code = (
        "import sys; from comfy_config import config_parser as c\n"
        "cfg = c.extract_node_configuration(sys.argv[1])\n"
        "print(cfg.tool_comfy.icon, cfg.tool_comfy.includes, cfg.project.supported_comfyui_version)\n"
    )
    comfy_dir = REPO / ".venv" / "comfyui"
    out = subprocess.run(
        [sys.executable, "-c", code, str(REPO)],
        cwd=comfy_dir,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    assert comfy["Icon"] in out.stdout and "'web'" in out.stdout and comfy["requires-comfyui"] in out.stdout


def test_requires_comfyui_is_the_version_the_tests_run():
    version = {}
    exec((REPO / ".venv" / "comfyui" / "comfyui_version.py").read_text(), version)
    assert pyproject()["tool"]["comfy"]["requires-comfyui"] == f">={version['__version__']}"


def test_an_old_torch_stops_the_pack_with_the_fix_and_comfyui_runs_on(tmp_path):
    import os

    from comfy_server import ComfyServer

    # The torch ComfyUI has is reported as 2.3.1 (a sitecustomize sets it before anything loads).
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text("import torch\ntorch.__version__ = '2.3.1'\n")
    path = os.pathsep.join(p for p in (str(site), os.environ.get("PYTHONPATH", "")) if p)
    server = ComfyServer(tmp_path / "comfy", env={"PYTHONPATH": path})
    server.start()
    try:
        info = server.object_info()
        assert "FlashTexLoadMesh" not in info and "KSampler" in info
        assert "FlashTex needs torch >= 2.4, and this ComfyUI has torch 2.3.1" in server.log_tail(400)
    finally:
        server.stop()
