"""A real ComfyUI server on 127.0.0.1 for node tests, driven through its HTTP API as users do.

The server comes from ``.venv/comfyui`` (made by ``scripts/setup.sh``); it runs with a temporary
base directory (models/, input/, output/, custom_nodes/) and this repository linked into its
custom_nodes. Tests talk to it only through HTTP: ``POST /prompt``, ``GET /history``,
``GET /object_info``, ``POST /interrupt``, ``POST /upload/image``.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import requests

REPO = Path(__file__).resolve().parents[1]
COMFY_DIR = REPO / ".venv" / "comfyui"
PACK_LINK_NAME = "comfyui-flashtex"


@dataclass
class PromptResult:
    """What a queued prompt ended with: outputs per node id, or the error ComfyUI reported."""

    prompt_id: str | None
    outputs: dict
    error: dict | None  # node_errors / execution_error message, None on success
    status_code: int = 200

    @property
    def ok(self) -> bool:
        return self.error is None

    def error_text(self) -> str:
        return json.dumps(self.error) if self.error else ""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ComfyServer:
    """Start, query and stop one ComfyUI process."""

    def __init__(self, base_dir: Path, port: int | None = None) -> None:
        self.base = Path(base_dir)
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen | None = None
        self.log_path = self.base / "server.log"

    @property
    def input_dir(self) -> Path:
        return self.base / "input"

    @property
    def output_dir(self) -> Path:
        return self.base / "output"

    def start(self, timeout_s: float = 180.0) -> None:
        if not (COMFY_DIR / "main.py").is_file():
            raise RuntimeError(f"no ComfyUI at {COMFY_DIR}; run scripts/setup.sh first")
        for sub in ("custom_nodes", "input", "output", "models"):
            (self.base / sub).mkdir(parents=True, exist_ok=True)
        link = self.base / "custom_nodes" / PACK_LINK_NAME
        if not link.exists():
            link.symlink_to(REPO, target_is_directory=True)
        log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "main.py",
                "--cpu",
                "--listen",
                "127.0.0.1",
                "--port",
                str(self.port),
                "--base-directory",
                str(self.base),
                "--disable-api-nodes",
                "--disable-auto-launch",
                "--database-url",
                "sqlite:///:memory:",
            ],
            cwd=COMFY_DIR,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"ComfyUI exited with {self.proc.returncode}:\n{self.log_tail()}")
            try:
                if requests.get(self.url + "/object_info", timeout=5).ok:
                    return
            except requests.RequestException:
                pass
            time.sleep(0.5)
        self.stop()
        raise RuntimeError(f"ComfyUI did not answer /object_info in {timeout_s:.0f} s:\n{self.log_tail()}")

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=20)

    def log_tail(self, lines: int = 60) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def object_info(self) -> dict:
        return requests.get(self.url + "/object_info", timeout=30).json()

    def upload(self, path: Path, subfolder: str = "3d") -> str:
        """Upload a file as the frontend's upload button does; returns the name a combo takes."""
        with open(path, "rb") as f:
            r = requests.post(
                self.url + "/upload/image",
                files={"image": (path.name, f)},
                data={"subfolder": subfolder, "type": "input", "overwrite": "true"},
                timeout=60,
            )
        r.raise_for_status()
        body = r.json()
        return f"{body['subfolder']}/{body['name']}" if body.get("subfolder") else body["name"]

    def images(self, result: PromptResult, node: str) -> list:
        """The images a node of a finished prompt showed (PreviewImage/SaveImage), as (H, W, 3)
        float32 arrays in [0, 1], fetched through ``GET /view`` as the frontend does."""
        import io

        import numpy as np
        from PIL import Image

        out = []
        for img in result.outputs[node]["images"]:
            r = requests.get(f"{self.url}/view", params=img, timeout=30)
            r.raise_for_status()
            out.append(
                np.asarray(Image.open(io.BytesIO(r.content)).convert("RGB")).astype(np.float32) / 255.0
            )
        return out

    def interrupt(self) -> None:
        requests.post(self.url + "/interrupt", timeout=10)

    def queue(self, graph: dict) -> tuple[int, dict]:
        r = requests.post(
            self.url + "/prompt", json={"prompt": graph, "client_id": uuid.uuid4().hex}, timeout=60
        )
        return r.status_code, r.json()

    def run(self, graph: dict, timeout_s: float = 600.0) -> PromptResult:
        """Queue ``graph`` (API format) and wait for it to finish via /history."""
        status, body = self.queue(graph)
        if status != 200:
            return PromptResult(None, {}, body, status)
        prompt_id = body["prompt_id"]
        return self.wait(prompt_id, timeout_s)

    def wait(self, prompt_id: str, timeout_s: float = 600.0) -> PromptResult:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if not self.alive():
                raise RuntimeError(f"ComfyUI died while running {prompt_id}:\n{self.log_tail()}")
            entry = requests.get(f"{self.url}/history/{prompt_id}", timeout=30).json().get(prompt_id)
            if (
                entry
                and entry.get("status", {}).get("completed") is not None
                and (entry["status"].get("status_str") in ("success", "error"))
            ):
                status = entry["status"]
                if status["status_str"] == "success":
                    return PromptResult(prompt_id, entry.get("outputs", {}), None)
                errors = [
                    m[1]
                    for m in status.get("messages", [])
                    if m[0] in ("execution_error", "execution_interrupted")
                ]
                return PromptResult(prompt_id, entry.get("outputs", {}), errors[-1] if errors else status)
            time.sleep(0.2)
        raise TimeoutError(f"prompt {prompt_id} did not finish in {timeout_s:.0f} s")


def object_info_of(url: str | None = None) -> dict:
    """``GET /object_info`` of the server at ``url``, or of a private one started from .venv for
    the call (what the generator scripts use when no server is given)."""
    import tempfile

    server = None
    if url is None:
        server = ComfyServer(Path(tempfile.mkdtemp(prefix="flashtex-object-info-")))
        server.start()
        url = server.url
    try:
        return requests.get(f"{url}/object_info", timeout=60).json()
    finally:
        if server is not None:
            server.stop()
