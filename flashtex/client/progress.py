"""A prompt's running node and step, from ComfyUI's websocket, as progress lines.

ComfyUI sends a client id's ``executing`` (``{"node", "prompt_id"}``) and ``progress``
(``{"value", "max", "node", "prompt_id"}``) messages on ``/ws?clientId=<id>``. This reads them
with websocket-client (the client ComfyUI's own API example uses) in a daemon thread, and turns
them into lines such as ``node 7 FlashTexSDSOptimize: step 120/400``: one on each new node, then
at most one every ``every`` seconds while a node reports steps.
"""

from __future__ import annotations

import json
import math
import threading
import time
import urllib.parse
from collections.abc import Callable

from .http import ServerAccess


class WebSocketError(OSError):
    """The websocket handshake was refused or a frame could not be read."""


class WebSocket:
    """The client end of one websocket: ``ws://``, or ``wss://`` (TLS, as behind a studio's proxy)
    with the access's CA bundle; the access's headers (a token) go with the handshake."""

    def __init__(self, url: str, timeout: float = 10.0, access: ServerAccess | None = None) -> None:
        import websocket

        parts = urllib.parse.urlsplit(url)
        if parts.scheme not in ("ws", "wss") or not parts.hostname:
            raise WebSocketError(f"{url!r} is not a ws:// or wss:// address")
        access = access or ServerAccess()
        self._closed = websocket.WebSocketConnectionClosedException
        try:
            self._ws = websocket.create_connection(
                url,
                timeout=timeout,
                header=[f"{name}: {value}" for name, value in access.headers],
                sslopt={"context": access.ssl_context()} if parts.scheme == "wss" else None,
                enable_multithread=True,
            )
        except websocket.WebSocketException as exc:
            raise WebSocketError(f"{url}: no websocket here ({exc})") from exc
        self._ws.settimeout(None)

    def recv(self) -> str | None:
        """The next text message (binary ones, ComfyUI's preview images, are skipped); None once
        the server closes the connection. Pings are answered as they come."""
        import websocket

        while True:
            try:
                opcode, data = self._ws.recv_data()
            except self._closed:
                return None
            except websocket.WebSocketException as exc:
                raise WebSocketError(str(exc)) from exc
            if opcode == websocket.ABNF.OPCODE_CLOSE:
                return None
            if opcode == websocket.ABNF.OPCODE_TEXT:
                return data.decode("utf-8", errors="replace") if isinstance(data, bytes) else data

    def send(self, text: str) -> None:
        """Send a text message (any length: websocket-client frames it)."""
        self._ws.send(text)

    def close(self) -> None:
        try:
            self._ws.close(timeout=1)
        except OSError:
            pass


def node_name(graph: dict, node_id: str) -> str:
    """``7 FlashTexSDSOptimize`` (with the node's title when it has one of its own)."""
    node = graph.get(str(node_id)) or {}
    class_type = node.get("class_type", "?")
    title = str((node.get("_meta") or {}).get("title") or "").strip()
    return f"{node_id} {class_type}" + (f' "{title}"' if title and title != class_type else "")


class ProgressFeed:
    """Progress lines for one prompt of a client id, from the server's websocket.

    Open it before queueing (messages are only sent to listeners already connected), then
    :meth:`follow` the prompt id the queue returns. Lines go to ``on_line``; ``every`` seconds
    at least between two step lines of the same node.
    """

    def __init__(self, ws: WebSocket, graph: dict, on_line: Callable[[str], None], every: float) -> None:
        self._ws, self._graph, self._on_line, self._every = ws, graph, on_line, every
        self._prompt: str | None = None
        self._early: list[dict] = []
        self._node: str | None = None
        self._last = -math.inf  # when the last step line went out: the first step of a node always does
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @classmethod
    def open(
        cls,
        url: str,
        client_id: str,
        graph: dict,
        on_line: Callable[[str], None],
        every: float = 5.0,
        access: ServerAccess | None = None,
    ) -> ProgressFeed | None:
        """A feed on the server at ``url`` (``http://``: ``ws://``; ``https://``: ``wss://``), or
        None when it has no websocket to give (``on_line`` then says so once)."""
        ws_url = url.replace("https://", "wss://", 1).replace("http://", "ws://", 1)
        try:
            ws = WebSocket(f"{ws_url}/ws?clientId={urllib.parse.quote(client_id)}", access=access)
        except OSError as exc:
            on_line(f"(no progress lines: the websocket at {ws_url}/ws did not open: {exc})")
            return None
        return cls(ws, graph, on_line, every)

    def follow(self, prompt_id: str) -> None:
        with self._lock:
            self._prompt = prompt_id
            early, self._early = self._early, []
        for message in early:
            self._handle(message)

    def _run(self) -> None:
        while True:
            try:
                text = self._ws.recv()
            except OSError:
                return
            if text is None:
                return
            try:
                message = json.loads(text)
            except ValueError:
                continue
            with self._lock:
                if self._prompt is None:  # before follow(): keep it for then
                    self._early.append(message)
                    continue
            self._handle(message)

    def _handle(self, message: dict) -> None:
        data = message.get("data") if isinstance(message, dict) else None
        if not isinstance(data, dict) or data.get("prompt_id") != self._prompt:
            return
        kind, node = message.get("type"), data.get("node")
        if kind == "executing" and node is not None and node != self._node:
            self._node, self._last = str(node), -math.inf
            self._on_line(f"node {node_name(self._graph, node)}")
        elif kind == "progress" and node is not None:
            now = time.monotonic()
            value, total = data.get("value"), data.get("max")
            if str(node) != self._node or now - self._last >= self._every or value == total:
                self._node, self._last = str(node), now
                self._on_line(f"node {node_name(self._graph, node)}: step {value}/{total}")

    def close(self) -> None:
        self._ws.close()
        self._thread.join(timeout=5)
