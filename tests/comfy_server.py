"""A real ComfyUI server on 127.0.0.1 for node tests, driven through its HTTP API as users do.

The server comes from ``.venv/comfyui`` (made by ``scripts/setup.sh``); it runs with a temporary
base directory (models/, input/, output/, custom_nodes/) and this repository linked into its
custom_nodes. Tests talk to it only through HTTP: ``POST /prompt``, ``GET /history``,
``GET /object_info``, ``POST /interrupt``, ``POST /upload/image``, and its websocket ``/ws``
(:class:`Events`), whose ``executing`` / ``progress`` messages let a test wait for a state of the
server instead of sleeping and hoping it got there.
"""

from __future__ import annotations

import json
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import requests
import websocket

from flashtex.client.server import (  # noqa: F401 - free_port, object_info_of: the tests' names
    PACK_LINK_NAME,
    PRIVATE_ARGS,
    ComfyProcess,
    free_port,
    object_info_of,
)

REPO = Path(__file__).resolve().parents[1]
COMFY_DIR = REPO / ".venv" / "comfyui"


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


def _data(message: dict) -> dict:
    """A websocket message's ``data`` (a dict for every JSON message ComfyUI sends)."""
    data = message.get("data")
    return data if isinstance(data, dict) else {}


class Events:
    """The JSON messages ComfyUI's websocket sends one client id, collected by a reader thread.

    ComfyUI sends a prompt's ``executing``, ``progress`` and ``execution_*`` messages to the
    client id it was queued with, and ``status`` (queue length) to everyone. Use as a context
    manager and queue with ``client_id=events.client_id``.
    """

    def __init__(self, url: str, client_id: str | None = None) -> None:
        self.client_id = client_id or uuid.uuid4().hex
        self.messages: list[dict] = []
        self._cond = threading.Condition()
        ws_url = url.replace("http://", "ws://", 1) + f"/ws?clientId={self.client_id}"
        self._ws = websocket.create_connection(ws_url, timeout=30)
        self._ws.settimeout(None)
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while True:
            try:
                message = self._ws.recv()
            except (websocket.WebSocketException, OSError):
                return
            if not message:  # the connection closed
                return
            if isinstance(message, bytes):  # preview images
                continue
            received = json.loads(message)
            received["_t"] = time.monotonic()  # when it arrived, for benchmarks' phase times
            with self._cond:
                self.messages.append(received)
                self._cond.notify_all()

    def wait_for(self, predicate: Callable[[dict], bool], timeout_s: float, what: str = "") -> dict:
        """The first message (since the connection opened) for which ``predicate(message)`` holds,
        waiting up to ``timeout_s`` for it; TimeoutError with the last messages otherwise."""
        deadline = time.monotonic() + timeout_s
        seen = 0
        with self._cond:
            while True:
                for message in self.messages[seen:]:
                    if predicate(message):
                        return message
                seen = len(self.messages)
                left = deadline - time.monotonic()
                if left <= 0:
                    tail = json.dumps(self.messages[-8:])[:2000]
                    raise TimeoutError(f"no {what or 'matching'} message in {timeout_s:.0f} s; last: {tail}")
                self._cond.wait(left)

    def progress(self, prompt_id: str, node: str) -> list[int]:
        """The ``value`` of every ``progress`` message of that prompt's node so far, in order."""
        with self._cond:
            return [
                _data(m)["value"]
                for m in self.messages
                if m.get("type") == "progress"
                and _data(m).get("prompt_id") == prompt_id
                and _data(m).get("node") == node
            ]

    def wait_progress(self, prompt_id: str, node: str, at_least: int, timeout_s: float) -> int:
        """Wait until that node of that prompt reports progress ``>= at_least``; returns the value."""
        message = self.wait_for(
            lambda m: (
                m.get("type") == "progress"
                and _data(m).get("prompt_id") == prompt_id
                and _data(m).get("node") == node
                and _data(m)["value"] >= at_least
            ),
            timeout_s,
            f"progress >= {at_least} of node {node}",
        )
        return _data(message)["value"]

    def close(self) -> None:
        self._ws.close()
        self._thread.join(timeout=10)

    def __enter__(self) -> Events:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class ComfyServer(ComfyProcess):
    """One ComfyUI process with a private home in ``base_dir`` and this pack linked in; the
    helpers below drive it as the frontend does."""

    def __init__(
        self,
        base_dir: Path,
        port: int | None = None,
        env: dict[str, str] | None = None,
        extra_args: tuple[str, ...] = (),
    ) -> None:
        if not (COMFY_DIR / "main.py").is_file():
            raise RuntimeError(f"no ComfyUI at {COMFY_DIR}; run scripts/setup.sh first")
        super().__init__(COMFY_DIR, port, base_dir, args=(*PRIVATE_ARGS, *extra_args), env=env)

    @property
    def input_dir(self) -> Path:
        return self.base / "input"

    @property
    def output_dir(self) -> Path:
        return self.base / "output"

    def saved_glb(self, result: PromptResult, node_id: str) -> Path:
        """The file that node ``node_id`` (an ExportGLB) of a finished prompt wrote: its first
        ``3d`` output, under :attr:`output_dir`."""
        saved = result.outputs[node_id]["3d"][0]
        return self.output_dir / saved["subfolder"] / saved["filename"]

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

    def upload_zip(self, path: Path) -> requests.Response:
        """POST an asset zip to the pack's /flashtex/upload_zip, as its upload button does."""
        with open(path, "rb") as f:
            return requests.post(
                self.url + "/flashtex/upload_zip", files={"file": (path.name, f)}, timeout=120
            )

    def upload_mesh(self, path: Path) -> str:
        """The name LoadMesh takes for a corpus file: a mesh uploaded, or a zip unpacked."""
        if path.suffix.lower() != ".zip":
            return self.upload(path)
        reply = self.upload_zip(path)
        assert reply.status_code == 200, reply.text
        return reply.json()["name"]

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

    def interrupt(self, prompt_id: str | None = None) -> None:
        """``POST /interrupt``: the running prompt, or only ``prompt_id`` if that one is running."""
        requests.post(self.url + "/interrupt", json={"prompt_id": prompt_id} if prompt_id else {}, timeout=10)

    def events(self, client_id: str | None = None) -> Events:
        """A websocket listener on this server (see :class:`Events`)."""
        return Events(self.url, client_id)

    def queue(self, graph: dict, client_id: str | None = None) -> tuple[int, dict]:
        r = requests.post(
            self.url + "/prompt",
            json={"prompt": graph, "client_id": client_id or uuid.uuid4().hex},
            timeout=60,
        )
        return r.status_code, r.json()

    def interrupt_at(
        self, graph: dict, node: str, step: int, timeout_s: float = 600.0
    ) -> tuple[PromptResult, int, int]:
        """Queue ``graph``, interrupt it once ``node`` has reported progress ``step``, and wait.

        Returns the result, the node's progress when the interrupt was sent and the last
        progress it reported; their difference is how many steps ran after the interrupt.
        """
        with self.events() as events:
            status, body = self.queue(graph, client_id=events.client_id)
            if status != 200:
                raise RuntimeError(f"the graph was refused: {body}")
            prompt_id = body["prompt_id"]
            first = events.wait_for(
                lambda m: (
                    _data(m).get("prompt_id") == prompt_id
                    and (
                        (
                            m["type"] == "progress"
                            and _data(m).get("node") == node
                            and _data(m)["value"] >= step
                        )
                        or m["type"] in ("execution_error", "execution_success")
                    )
                ),
                timeout_s,
                f"progress >= {step} of node {node}",
            )
            if first["type"] != "progress":  # it ended before it could be interrupted
                raise RuntimeError(f"the prompt ended before node {node} reached step {step}: {first}")
            at = _data(first)["value"]
            self.interrupt(prompt_id)
            result = self.wait(prompt_id, timeout_s)
            # The prompt's last message: nothing of it can follow the end of its execution.
            events.wait_for(
                lambda m: (
                    m.get("type") in ("execution_interrupted", "execution_error", "execution_success")
                    and _data(m).get("prompt_id") == prompt_id
                ),
                timeout_s,
                "end-of-prompt",
            )
            return result, at, max(events.progress(prompt_id, node))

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
