"""Start and stop a ComfyUI server process on 127.0.0.1 with this pack, standard library only.

Used by the Ray workers (each starts its own server), the node-reference and workflow scripts
(a private server for one ``/object_info``) and the tests.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .http import ComfyClient, ComfyError

PACK_ROOT = Path(__file__).resolve().parents[2]
PACK_LINK_NAME = "comfyui-flashtex"
# A private server's command line: on the CPU, no API nodes, no database file left behind.
PRIVATE_ARGS = ("--cpu", "--disable-api-nodes", "--database-url", "sqlite:///:memory:")


def free_port() -> int:
    """A TCP port free on 127.0.0.1 just now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _parent_death_signal() -> None:
    """In the child, before exec: ask Linux for SIGTERM when the parent dies (prctl)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the server outlives a killed parent
        pass


def pack_installed(comfy_dir: Path) -> bool:
    """Whether ``comfy_dir/custom_nodes`` has this pack (as a folder or a link to it)."""
    nodes = Path(comfy_dir) / "custom_nodes"
    try:
        return any(p.resolve() == PACK_ROOT for p in nodes.iterdir())
    except OSError:
        return False


def find_comfyui(explicit: str | os.PathLike | None = None) -> Path:
    """The ComfyUI folder (the one with ``main.py``) to start.

    In order: ``explicit``; ``$FLASHTEX_COMFYUI``; the ComfyUI this pack is installed in (the
    pack's folder is ``ComfyUI/custom_nodes/<pack>``); the pack's development copy
    ``.venv/comfyui`` (made by ``scripts/setup.sh``).

    Raises:
        FileNotFoundError: none of those has a ``main.py``; the message lists where it looked.
    """
    candidates = [
        Path(explicit) if explicit else None,
        Path(os.environ["FLASHTEX_COMFYUI"]) if os.environ.get("FLASHTEX_COMFYUI") else None,
        PACK_ROOT.parent.parent if PACK_ROOT.parent.name == "custom_nodes" else None,
        PACK_ROOT / ".venv" / "comfyui",
    ]
    looked = []
    for c in candidates:
        if c is None:
            continue
        if (c / "main.py").is_file():
            return c.resolve()
        looked.append(str(c))
        if c is candidates[0]:  # an explicit folder that is not ComfyUI is an error, not a hint
            break
    raise FileNotFoundError(
        "no ComfyUI found (looked in " + ", ".join(looked) + "); pass its folder (the one with main.py)"
    )


class ComfyProcess:
    """One ComfyUI server process, listening on 127.0.0.1 only.

    ``base_dir`` given: a private ComfyUI home (models/, input/, output/, custom_nodes/ with this
    pack linked in), as the tests and scripts use; none: the ComfyUI folder's own, with the pack
    installed there. ``args`` are added to ComfyUI's command line (``--cpu``, ...).
    ``die_with_parent`` (Linux): the server gets SIGTERM when the process that started it dies,
    even by SIGKILL, so a killed Ray worker leaves no server behind.
    """

    def __init__(
        self,
        comfy_dir: str | os.PathLike | None = None,
        port: int | None = None,
        base_dir: str | os.PathLike | None = None,
        args: tuple[str, ...] = (),
        env: dict[str, str] | None = None,
        python: str = sys.executable,
        die_with_parent: bool = False,
    ) -> None:
        self.die_with_parent = die_with_parent
        self.comfy_dir = find_comfyui(comfy_dir)
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.base = Path(base_dir) if base_dir else None
        self.args = tuple(args)
        self.env = {**os.environ, **(env or {})}
        self.python = python
        self.proc: subprocess.Popen | None = None
        logs = self.base if self.base else Path(tempfile.mkdtemp(prefix="flashtex-comfyui-"))
        self.log_path = logs / f"server-{self.port}.log"

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    def command(self) -> list[str]:
        cmd = [self.python, "main.py", "--listen", "127.0.0.1", "--port", str(self.port)]
        cmd += ["--disable-auto-launch", *self.args]
        if self.base is not None:
            cmd += ["--base-directory", str(self.base)]
        elif not pack_installed(self.comfy_dir):
            cmd += ["--extra-model-paths-config", str(self._pack_config())]
        return cmd

    def _pack_config(self) -> Path:
        """An extra_model_paths.yaml that adds a custom_nodes folder holding only this pack, for a
        ComfyUI it is not installed in (the server keeps its own models, input and output)."""
        folder = self.log_path.parent / f"pack-{self.port}"
        nodes = folder / "custom_nodes"
        nodes.mkdir(parents=True, exist_ok=True)
        link = nodes / PACK_LINK_NAME
        if not link.exists():
            link.symlink_to(PACK_ROOT, target_is_directory=True)
        config = folder / "extra_model_paths.yaml"
        config.write_text(f"flashtex_pack:\n  custom_nodes: {json.dumps(str(nodes))}\n", encoding="utf-8")
        return config

    def start(self, timeout_s: float = 180.0) -> None:
        """Start it and wait until it answers ``/object_info`` (custom nodes loaded).

        Raises:
            RuntimeError: it exited, or did not answer in ``timeout_s`` (with its log's tail).
        """
        if self.base is not None:
            for sub in ("custom_nodes", "input", "output", "models"):
                (self.base / sub).mkdir(parents=True, exist_ok=True)
            link = self.base / "custom_nodes" / PACK_LINK_NAME
            if not link.exists():
                link.symlink_to(PACK_ROOT, target_is_directory=True)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, "wb") as log:
            self.proc = subprocess.Popen(
                self.command(),
                cwd=self.comfy_dir,
                env=self.env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                preexec_fn=_parent_death_signal if self.die_with_parent else None,
            )
        client = ComfyClient(self.url, request_timeout=5.0)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"ComfyUI exited with {self.proc.returncode}:\n{self.log_tail()}")
            try:
                client.object_info("FlashTexLoadMesh")
                return
            except ComfyError:
                time.sleep(0.5)
        self.stop()
        raise RuntimeError(f"ComfyUI did not answer /object_info in {timeout_s:.0f} s:\n{self.log_tail()}")

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self) -> None:
        """SIGTERM its process group, SIGKILL after 20 s."""
        if self.proc is None or self.proc.poll() is not None:
            return
        try:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=20)
        except ProcessLookupError:
            pass

    def log_tail(self, lines: int = 60) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


def object_info_of(url: str | None = None, comfy_dir: str | os.PathLike | None = None) -> dict:
    """``GET /object_info`` of the server at ``url``, or of a private one (a temporary home with
    this pack, on the CPU) started for the call: what the generator scripts use."""
    server = None
    if url is None:
        server = ComfyProcess(
            comfy_dir, base_dir=tempfile.mkdtemp(prefix="flashtex-object-info-"), args=PRIVATE_ARGS
        )
        server.start()
        url = server.url
    try:
        return ComfyClient(url).object_info()
    finally:
        if server is not None:
            server.stop()
