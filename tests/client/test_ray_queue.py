"""``python -m flashtex queue --ray``: a local Ray cluster, two actors each with a real ComfyUI.

Everything runs inside a private network namespace (``unshare -n`` with only ``lo`` up), where
Ray can bind nothing but 127.0.0.1 (outside one it binds the machine's interface address even
when told 127.0.0.1). The scenarios themselves are in tests/ray_scenario.py; this file builds
their inputs and checks what they saw, the manifests and every GLB (Khronos validator).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import trimesh
from comfy_server import REPO
from gltf_check import validate
from graphs import model_free_workflow

SCENARIO = REPO / "tests" / "ray_scenario.py"
JOBS = 6

pytest.importorskip("ray", reason="Ray is a test dependency (requirements-dev.txt): run scripts/setup.sh")


def _namespace_works() -> bool:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    probe = subprocess.run(["unshare", "-n", "ip", "link", "set", "lo", "up"], capture_output=True)
    return probe.returncode == 0


pytestmark = pytest.mark.skipif(
    not _namespace_works(), reason="needs root for unshare -n (a loopback-only network namespace), as CI has"
)


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ray")
    (root / "meshes").mkdir()
    rows = []
    for i in range(JOBS):
        mesh = trimesh.creation.icosphere(subdivisions=2) if i % 2 else trimesh.creation.box()
        mesh.export(root / "meshes" / f"m{i}.obj")
        rows.append(f"meshes/m{i}.obj,job {i}\n")
    (root / "jobs.csv").write_text("mesh,prompt\n" + "".join(rows))
    graph = model_free_workflow()
    graph["6"]["inputs"]["resolution"] = 1024  # a job takes long enough (~4 s) to be caught running
    (root / "workflow.json").write_text(json.dumps(graph))
    return root


def run_scenario(work: Path, name: str) -> dict:
    script = f"ip link set lo up && exec {sys.executable} {SCENARIO} {work} {name}"
    command = ["unshare", "-n", "sh", "-c", script]
    run = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=900, check=False)
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-4000:]
    return json.loads((work / f"{name}.json").read_text())


def check_outputs(out: Path) -> dict:
    jobs = json.loads((out / "manifest.json").read_text())["jobs"]
    assert len(jobs) == JOBS and all(r["status"] == "done" for r in jobs.values()), jobs
    glbs = [out / r["output"] for r in jobs.values()]
    for report in validate(*glbs):
        assert report["numErrors"] == 0, report["messages"]
    return jobs


def test_a_killed_server_is_restarted_by_ray_and_its_job_retried(work):
    seen = run_scenario(work, "fault")
    assert seen["returncode"] == 0, seen["log"]
    log = seen["log"]
    assert f"{JOBS}/{JOBS} done (0 skipped as done before), 0 failed" in log, log
    assert "died; restarting this worker" in log, log
    jobs = check_outputs(work / "fault")
    workers = {r["server"].split(" (")[0] for r in jobs.values()}
    assert workers == {"ray worker 0", "ray worker 1"}, "both actors did work"
    # The job that was running on the killed server finished through another prompt (the retry),
    # on a server other than the killed one.
    prompts = {r["prompt_id"] for r in jobs.values()}
    assert seen["killed_prompt"] not in prompts
    assert all(f":{seen['killed_port']})" not in r["server"] for r in jobs.values())
    # Progress lines from the workers name the running node and its step.
    assert "FlashTexBakeUV: step" in log


def test_an_interrupted_driver_leaves_nothing_running_and_a_rerun_finishes(work):
    seen = run_scenario(work, "resume")
    assert seen["first_returncode"] == 130, seen["first_log"]
    statuses = [r["status"] for r in seen["after_interrupt"].values()]
    assert "running" not in statuses, statuses
    done_first = statuses.count("done")
    assert done_first >= 2
    assert seen["servers_left"] == [], "no worker's ComfyUI outlives the interrupted run"
    assert seen["returncode"] == 0, seen["log"]
    assert seen["log"].count("] skip ") == done_first
    assert f"{JOBS}/{JOBS} done ({done_first} skipped as done before)" in seen["log"]
    check_outputs(work / "resume")
