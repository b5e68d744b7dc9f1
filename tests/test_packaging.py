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
    assert sorted(reqs) == sorted(pyproject()["project"]["dependencies"])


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
