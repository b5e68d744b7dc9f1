"""The Ray backend's fault scenarios, run by tests/client/test_ray_queue.py inside a private network
namespace (``unshare -n``: only 127.0.0.1), where Ray and every ComfyUI it starts stay on loopback.

    python tests/ray_scenario.py WORKDIR fault|resume

WORKDIR holds jobs.csv and workflow.json; the scenario writes WORKDIR/<scenario>.json with what
it saw, for the test to check (the test also checks the GLBs and the manifest itself).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import psutil

REPO = Path(__file__).resolve().parents[1]


def queue_command(work: Path, out: Path) -> list[str]:
    return [
        sys.executable, "-m", "flashtex", "queue", str(work / "jobs.csv"), "--workflow",
        str(work / "workflow.json"), "--out", str(out), "--ray", "--workers", "2", "--cpu",
    ]  # fmt: skip


def manifest(out: Path) -> dict:
    try:
        return json.loads((out / "manifest.json").read_text())["jobs"]
    except (OSError, ValueError, KeyError):
        return {}


def worker_servers() -> list[tuple[int, int]]:
    """(pid, port) of each ComfyUI a Ray worker started (its parent is a ``ray::ComfyWorker``)."""
    found = []
    for proc in psutil.process_iter(["pid", "cmdline"]):
        cmd = proc.info["cmdline"] or []
        if "main.py" not in cmd or "--port" not in cmd:
            continue
        try:
            parent = " ".join(proc.parent().cmdline())
        except (psutil.Error, AttributeError):
            continue
        if "ComfyWorker" in parent:
            found.append((proc.info["pid"], int(cmd[cmd.index("--port") + 1])))
    return found


def running_prompt(port: int) -> str | None:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/queue", timeout=5) as r:
            running = json.load(r).get("queue_running") or []
    except OSError:
        return None
    return running[0][1] if running else None


def wait_until(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise TimeoutError(f"no {what} in {timeout_s:.0f} s")


def fault(work: Path) -> dict:
    """Kill (SIGKILL) the ComfyUI of one worker while it runs a job; the run must still finish."""
    out = work / "fault"
    driver = subprocess.Popen(queue_command(work, out), cwd=REPO, stderr=subprocess.PIPE, text=True)

    def busy_server():
        for pid, port in worker_servers():
            prompt = running_prompt(port)
            if prompt:
                return pid, port, prompt
        return None

    pid, port, prompt = wait_until(busy_server, 240, "worker server running a prompt")
    os.kill(pid, signal.SIGKILL)
    _, err = driver.communicate(timeout=400)
    return {"returncode": driver.returncode, "log": err, "killed_pid": pid, "killed_port": port,
            "killed_prompt": prompt}  # fmt: skip


def resume(work: Path) -> dict:
    """Ctrl-C the driver after two jobs are done, then run the same command again."""
    out = work / "resume"
    driver = subprocess.Popen(queue_command(work, out), cwd=REPO, stderr=subprocess.PIPE, text=True)
    done = lambda: sum(r.get("status") == "done" for r in manifest(out).values())  # noqa: E731
    wait_until(lambda: done() >= 2, 240, "2 jobs done")
    driver.send_signal(signal.SIGINT)
    _, first_log = driver.communicate(timeout=120)
    after_interrupt = manifest(out)
    servers_left = worker_servers()
    again = subprocess.run(queue_command(work, out), cwd=REPO, capture_output=True, text=True, timeout=400)
    return {"first_returncode": driver.returncode, "first_log": first_log, "after_interrupt": after_interrupt,
            "servers_left": servers_left, "returncode": again.returncode, "log": again.stderr}  # fmt: skip


if __name__ == "__main__":
    workdir, scenario = Path(sys.argv[1]), sys.argv[2]
    result = {"fault": fault, "resume": resume}[scenario](workdir)
    (workdir / f"{scenario}.json").write_text(json.dumps(result, indent=1))
