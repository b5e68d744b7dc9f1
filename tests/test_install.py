"""The client as a pipeline installs it: a wheel built from the checkout, in a fresh venv with no
torch and no ComfyUI, runs ``flashtex queue`` against a real server."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import trimesh
from comfy_server import REPO
from graphs import model_free_workflow


def run(cmd: list, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, check=False, **kwargs)


def test_the_wheel_installs_without_torch_and_queues_a_batch(comfy, tmp_path):
    # The checkout's package files only, so the build writes nothing into the checkout.
    source = tmp_path / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(REPO / name, source / name)
    shutil.copytree(REPO / "flashtex", source / "flashtex", ignore=shutil.ignore_patterns("__pycache__"))
    wheels = tmp_path / "wheels"
    pip_wheel = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
    built = run([*pip_wheel, "-w", wheels, source], timeout=300)
    assert built.returncode == 0, built.stderr[-3000:]
    (wheel,) = wheels.glob("flashtex-*.whl")
    venv = tmp_path / "venv"
    made = run([sys.executable, "-m", "venv", venv], timeout=300)
    assert made.returncode == 0, made.stderr[-3000:]
    py = venv / "bin" / "python"
    installed = run([py, "-m", "pip", "install", "-q", wheel], timeout=600)
    assert installed.returncode == 0, installed.stderr[-3000:]
    code = "import importlib.util as u; print([m for m in ('torch', 'numpy', 'comfy') if u.find_spec(m)])"
    probe = run([py, "-c", code])
    assert probe.stdout.strip() == "[]", probe.stdout + probe.stderr  # a plain Python
    # The console script, from outside the checkout.
    trimesh.creation.icosphere(subdivisions=1).export(tmp_path / "ball.obj")
    (tmp_path / "jobs.csv").write_text("mesh,prompt\nball.obj,a ball\n")
    (tmp_path / "wf.json").write_text(json.dumps(model_free_workflow()))
    out = tmp_path / "out"
    queue = [venv / "bin" / "flashtex", "queue", "jobs.csv", "--workflow", "wf.json"]
    queued = run([*queue, "--server", comfy.url, "--out", out], cwd=tmp_path, timeout=300)
    assert queued.returncode == 0, queued.stdout[-2000:] + queued.stderr[-3000:]
    assert len(list(out.glob("ball_*.glb"))) == 1
    assert "node 7 FlashTexExportGLB" in queued.stderr  # progress lines, over the websocket
    # The library's own commands say what they need.
    demo = run([venv / "bin" / "flashtex", "demo", "-o", tmp_path / "demo.glb"], cwd=tmp_path, timeout=120)
    assert demo.returncode == 2 and "needs torch" in demo.stderr and "flashtex[library]" in demo.stderr
