"""The suite's own guard rails: a hanging test fails by itself, named, and the run goes on."""

from __future__ import annotations

import subprocess
import sys

from comfy_server import REPO


def test_every_test_of_this_run_has_a_time_limit(pytestconfig):
    assert 0 < float(pytestconfig.getini("timeout")) <= 600
    assert pytestconfig.getini("timeout_method") == "signal"


def test_a_hanging_test_fails_alone_with_its_name(tmp_path):
    (tmp_path / "test_hang.py").write_text(
        "import time\n\ndef test_hangs():\n    time.sleep(120)\n\ndef test_after():\n    pass\n"
    )
    # This project's pytest settings (pyproject.toml), with the limit lowered for the test.
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-c", str(REPO / "pyproject.toml"), "--rootdir", str(tmp_path),
         "-o", "timeout=3", "-p", "no:cacheprovider", str(tmp_path / "test_hang.py")],
        capture_output=True, text=True, timeout=90, check=False,
    )  # fmt: skip
    out = run.stdout + run.stderr
    assert run.returncode == 1, out
    assert "Timeout (>3.0s) from pytest-timeout" in out, out
    assert "FAILED" in out and "test_hang.py::test_hangs" in out and "1 failed, 1 passed" in out, out
