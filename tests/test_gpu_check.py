"""bench/gpu_check.py, the one-command GPU check, run here at toy sizes on the CPU.

The GPU figures themselves need a GPU machine (docs/benchmarks.md, "GPU check"); this keeps the command
working between the times one is lent: every part runs, the table and the JSON have every
figure, and a missing figure makes the command fail.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import torch
from comfy_server import REPO


def test_smoke_run_on_the_cpu_measures_every_figure(tmp_path):
    out = tmp_path / "figures.json"
    run = subprocess.run(
        [sys.executable, "bench/gpu_check.py", "--smoke", "--device", "cpu", "--out", str(out)],
        cwd=REPO, capture_output=True, text=True, timeout=280, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    figures = json.loads(out.read_text())
    assert figures["a_cpu"]["iteration_s"] > 0 and figures["a_cpu"]["visibility"] > 0
    sds = figures["b_sds_iteration"]
    # Durations are positive; the pack's share is a difference of timings (total - diffusion -
    # encoder), which on a loaded CPU can come out below 0: only that it was measured is checked.
    assert sds["diffusion"] > 0 and sds["encoder"] > 0 and math.isfinite(sds["pack_share"])
    for run_name in ("b_relightable", "b_depth"):
        nodes = figures[run_name]["nodes"]
        assert list(nodes)[0] == "LoadMesh" and list(nodes)[-1] == "ExportGLB" and len(nodes) == 10
    # On the CPU, Embree is compared with the torch rasteriser: two renderers, which differ only
    # at triangle edges (float round-off).
    assert set(figures["c_agreement"]) == {"embree"}
    assert 0.999 < figures["c_agreement"]["embree"]["face_agreement"] <= 1.0
    assert (
        "| (b) relightable run, end to end |" in run.stdout
        and "missing" not in run.stdout.split("| (b) re")[1]
    )


def test_a_missing_figure_is_reported():
    sys.path.insert(0, str(REPO / "bench"))
    try:
        import gpu_check
    finally:
        sys.path.remove(str(REPO / "bench"))
    full = {
        "a_cpu": {"iteration_s": 1.0},
        "b_sds_iteration": {"pack_share": 0.05},
        "b_relightable": {"total_s": 90.0, "peak_vram_gib": 6.0},
        "b_depth": {"total_s": 40.0, "peak_vram_gib": None},
        "c_agreement": {"torch": {"face_agreement": 1.0}, "embree": {"face_agreement": 1.0}},
    }
    assert gpu_check.missing(full, torch.device("cpu")) == []
    assert gpu_check.missing(full, torch.device("cuda")) == ["a_cuda.iteration_s", "b_depth.peak_vram_gib"]
    assert gpu_check.missing({}, torch.device("cpu"), "c") == ["c_agreement.embree"]


def test_phase_timer_refuses_a_phase_that_never_ran():
    """A timed function that moved (or a run that skips a phase) must not time as zero: planted
    here as a block that shades nothing."""
    sys.path.insert(0, str(REPO / "bench"))
    try:
        import gpu_check
    finally:
        sys.path.remove(str(REPO / "bench"))
    import pytest

    with pytest.raises(RuntimeError, match="no call timed for"):
        with gpu_check.PhaseTimer(torch.device("cpu")):
            x = torch.ones(2, requires_grad=True)
            (x * 2).sum().backward()


def test_family_part_runs_every_family_at_stand_in_sizes(tmp_path):
    """Part (d), one SDS iteration per model family, at the stand-ins' sizes on the CPU."""
    out = tmp_path / "families.json"
    run = subprocess.run(
        [sys.executable, "bench/gpu_check.py", "--smoke", "--device", "cpu", "--parts", "d",
         "--out", str(out)],
        cwd=REPO, capture_output=True, text=True, timeout=280, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    figures = json.loads(out.read_text())
    for name in ("sdxl", "sd35m", "flux", "zimage"):
        assert figures[f"d_{name}"]["diffusion"] > 0 and math.isfinite(figures[f"d_{name}"]["pack_share"])
