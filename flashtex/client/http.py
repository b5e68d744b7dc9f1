"""A small client for ComfyUI's HTTP API, standard library only (no ComfyUI import).

It speaks the same endpoints the ComfyUI frontend uses::

    POST /upload/image   multipart ``image`` (any file type, meshes too) -> {"name", "subfolder", "type"}
    POST /prompt         {"prompt": API graph, "client_id"} -> {"prompt_id", "number", "node_errors"}
    GET  /prompt         {"exec_info": {"queue_remaining": N}}
    GET  /history/<id>   {id: {"prompt", "outputs", "status": {"status_str", "completed", "messages"}}}
    GET  /view           a file from output/ (or input/, temp/)
    GET  /object_info    every node's inputs, with the options of each combo (model files, ...)
    GET  /queue          {"queue_running": [...], "queue_pending": [...]}, items [number, prompt id, ...]
    GET  /internal/folder_paths   {folder name: [paths]}, where the server looks for model files
    POST /flashtex/upload_zip     (the pack's) multipart ``file`` = an asset zip -> {"name", "meshes"}
    POST /queue          {"delete": [prompt ids]}
    POST /interrupt      {"prompt_id": id} stops that prompt if it is running

A prompt's end is found by polling ``/history``; its running node and step come from the
websocket (:mod:`flashtex.client.progress`).
"""

from __future__ import annotations

import http.client
import json
import os
import ssl
import time
import urllib.error
import urllib.parse
import urllib.request
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

DEFAULT_URL = "http://127.0.0.1:8188"
_LOOPBACK = {"127.0.0.1", "localhost", "::1", "[::1]"}

START_HINT = (
    "start ComfyUI in its folder with `python main.py --listen 127.0.0.1` (add `--port N` for another "
    "port) and pass its address with --server http://127.0.0.1:N"
)


class ComfyError(RuntimeError):
    """ComfyUI refused a request, reported an error, or could not be reached."""


class ServerUnreachable(ComfyError):
    """Nothing answers at the server's address (connection refused, timeout, broken connection)."""

    def __init__(self, url: str, reason: str) -> None:
        self.url = url
        self.reason = reason
        super().__init__(f"no ComfyUI answers at {url} ({reason}); {START_HINT}")


class AccessRefused(ServerUnreachable):
    """The server (or a proxy in front of it) answered 401 or 403: credentials missing or refused.

    A :class:`ServerUnreachable` as the run is concerned (no job can go there; exit code 2), with
    its own message: the server did answer."""

    def __init__(self, url: str, status: int, path: str) -> None:
        if status == 401:
            why = (
                "it wants credentials: put the token in an environment variable and name it with "
                "--token-env NAME (sent as 'Authorization: Bearer <token>'), or send a header with "
                "--header 'Name: value'"
            )
        else:
            why = "the credentials sent are not accepted there: check --token-env / --header"
        self.url, self.reason, self.status = url, f"HTTP {status} for {path}; {why}", status
        ComfyError.__init__(self, f"{url} refused the request (HTTP {status} for {path}): {why}")


@dataclass(frozen=True)
class ServerAccess:
    """How to reach a server behind a studio's proxy: headers sent on every request and on the
    websocket handshake, and the CA bundle that vouches for its TLS certificate.

    The header values (a token among them) are never printed: :func:`repr` shows their names.
    """

    headers: tuple[tuple[str, str], ...] = ()
    ca_bundle: str | None = None

    def __repr__(self) -> str:
        names = ", ".join(name for name, _ in self.headers)
        return f"ServerAccess(headers=[{names}], ca_bundle={self.ca_bundle!r})"

    @classmethod
    def from_options(
        cls, headers: list[str] | None = None, token_env: str | None = None, ca_bundle: str | None = None
    ) -> ServerAccess:
        """From ``--header NAME:VALUE`` (repeatable), ``--token-env VAR`` and ``--ca-bundle FILE``.

        Raises:
            ValueError: a header without a name, a token variable that is not set (or empty), a
                CA bundle that is not a file.
        """
        pairs = []
        for text in headers or []:
            name, sep, value = text.partition(":")
            name = name.strip()
            if not sep or not name or any(c in name for c in " \t\r\n") or "\n" in value or "\r" in value:
                raise ValueError(
                    f"--header {text.split(':')[0]!r}...: give it as NAME:VALUE, one header each"
                )
            pairs.append((name, value.strip()))
        if token_env:
            token = os.environ.get(token_env, "")
            if not token.strip():
                raise ValueError(f"--token-env {token_env}: that environment variable is not set (or empty)")
            pairs.append(("Authorization", f"Bearer {token.strip()}"))
        if ca_bundle is not None and not os.path.isfile(ca_bundle):
            raise ValueError(f"--ca-bundle {ca_bundle}: no such file (a PEM file of CA certificates)")
        return cls(tuple(pairs), ca_bundle)

    def ssl_context(self) -> ssl.SSLContext:
        """The TLS context for https:// and wss://: the system's CAs, or the bundle's."""
        return ssl.create_default_context(cafile=self.ca_bundle)


class PromptRejected(ComfyError):
    """``POST /prompt`` refused the graph (HTTP 400, or node errors in the validation)."""

    def __init__(self, error: Any, node_errors: dict | None, status: int = 400) -> None:
        self.error = error
        self.node_errors = node_errors or {}
        self.status = status
        super().__init__("ComfyUI refused the workflow: " + format_prompt_error(error, self.node_errors))


class ExecutionFailed(ComfyError):
    """A queued prompt stopped with an ``execution_error`` (or was interrupted)."""

    def __init__(self, prompt_id: str, details: dict) -> None:
        self.prompt_id = prompt_id
        self.details = details
        super().__init__(format_execution_error(details))


def _multipart(
    fields: dict[str, str],
    file_field: str,
    filename: str,
    data: bytes,
    mime: str = "application/octet-stream",
) -> tuple[bytes, dict[str, str]]:
    """A ``multipart/form-data`` body of text ``fields`` and one file, and its Content-Type header."""
    boundary = "----flashtex" + uuid.uuid4().hex
    quoted = filename.replace("\\", "_").replace('"', "%22").replace("\r", "").replace("\n", "")
    parts = [
        f'--{boundary}\r\nContent-Disposition: form-data; name="{key}"\r\n\r\n{value}\r\n'.encode()
        for key, value in fields.items()
    ]
    parts.append(
        f'--{boundary}\r\nContent-Disposition: form-data; name="{file_field}"; filename="{quoted}"\r\n'
        f"Content-Type: {mime}\r\n\r\n".encode()
        + data
        + f"\r\n--{boundary}--\r\n".encode()
    )
    return b"".join(parts), {"Content-Type": f"multipart/form-data; boundary={boundary}"}


class UploadRefused(ComfyError):
    """The server refused an upload for what the file is (an unsafe or meshless zip): permanent."""


class PromptTimeout(ComfyError, TimeoutError):
    """A prompt did not finish in the time given to :meth:`ComfyClient.wait`."""


def format_prompt_error(error: Any, node_errors: dict | None) -> str:
    """One readable text from the ``error`` and ``node_errors`` of a refused ``POST /prompt``."""
    parts = []
    if isinstance(error, dict):
        text = error.get("message") or error.get("type") or ""
        details = error.get("details")
        parts.append(f"{text}: {details}" if details and details != text else str(text))
    elif error:
        parts.append(str(error))
    for node_id, entry in sorted((node_errors or {}).items(), key=lambda kv: _node_sort_key(kv[0])):
        class_type = entry.get("class_type", "?") if isinstance(entry, dict) else "?"
        errors = entry.get("errors", []) if isinstance(entry, dict) else []
        for err in errors or [{}]:
            message = err.get("message", "error")
            details = err.get("details")
            parts.append(f"node {node_id} ({class_type}): {message}" + (f" [{details}]" if details else ""))
    return "; ".join(p for p in parts if p) or "no details given"


def format_execution_error(details: dict) -> str:
    """The node, its type and the exception message of an ``execution_error`` history message."""
    if not details:
        return "the prompt failed without an error message"
    message = str(details.get("exception_message") or details.get("message") or "").strip()
    node = details.get("node_id")
    if not message:  # execution_interrupted carries no message
        message = "interrupted" if node is not None else json.dumps(details)
    kind = details.get("exception_type")
    if kind and kind not in ("ValueError", "RuntimeError", "Exception") and not message.startswith(kind):
        message = f"{kind}: {message}"
    return (f"node {node} ({details.get('node_type', '?')}): " if node is not None else "") + message


def _node_sort_key(node_id: str) -> tuple:
    return (0, int(node_id), "") if str(node_id).isdigit() else (1, 0, str(node_id))


class ComfyClient:
    """Talk to one ComfyUI server at ``url`` (e.g. ``http://127.0.0.1:8188``)."""

    def __init__(
        self, url: str = DEFAULT_URL, request_timeout: float = 60.0, access: ServerAccess | None = None
    ) -> None:
        url = url.strip().rstrip("/")
        if "://" not in url:
            url = "http://" + url
        parsed = urllib.parse.urlsplit(url)
        if parsed.scheme not in ("http", "https") or not parsed.netloc:
            raise ValueError(f"{url!r} is not a server address; give one like {DEFAULT_URL}")
        self.url = url
        self.request_timeout = request_timeout
        # A proxy from the environment must not catch loopback traffic (no_proxy rarely lists it).
        handlers: list = [urllib.request.ProxyHandler({})] if parsed.hostname in _LOOPBACK else []
        self.access = access or ServerAccess()
        if parsed.scheme == "https":
            handlers.append(urllib.request.HTTPSHandler(context=self.access.ssl_context()))
        self._opener = urllib.request.build_opener(*handlers)

    def __repr__(self) -> str:
        return f"ComfyClient({self.url!r})"

    # -- HTTP plumbing -------------------------------------------------------------------------

    def _open(
        self,
        method: str,
        path: str,
        body: bytes | None = None,
        headers: dict | None = None,
        params: dict | None = None,
        timeout: float | None = None,
    ):
        url = self.url + path + ("?" + urllib.parse.urlencode(params) if params else "")
        req = urllib.request.Request(
            url, data=body, method=method, headers={**dict(self.access.headers), **(headers or {})}
        )
        try:
            return self._opener.open(req, timeout=timeout or self.request_timeout)
        except urllib.error.HTTPError as exc:
            if exc.code in (401, 403):
                exc.close()
                raise AccessRefused(self.url, exc.code, path) from None
            raise
        except urllib.error.URLError as exc:
            reason = str(exc.reason)
            if isinstance(exc.reason, ssl.SSLCertVerificationError):
                reason += (
                    "; pass the CA bundle (PEM) that signed the server's certificate with --ca-bundle FILE"
                )
            raise ServerUnreachable(self.url, reason) from exc
        except (OSError, ValueError, http.client.HTTPException) as exc:  # resets, timeouts, bad replies
            raise ServerUnreachable(self.url, f"{type(exc).__name__}: {exc}") from exc

    def _request(
        self,
        method: str,
        path: str,
        *,
        json_body: Any = None,
        body: bytes | None = None,
        headers: dict | None = None,
        params: dict | None = None,
        timeout: float | None = None,
    ) -> tuple[int, bytes]:
        """``(status, body)``; HTTP error statuses are returned, connection failures raise."""
        headers = dict(headers or {})
        if json_body is not None:
            body = json.dumps(json_body).encode()
            headers["Content-Type"] = "application/json"
        try:
            with self._open(method, path, body, headers, params, timeout) as resp:
                return resp.status, resp.read()
        except urllib.error.HTTPError as exc:
            with exc:
                return exc.code, exc.read()
        except (OSError, ValueError, http.client.HTTPException) as exc:  # dropped while reading
            raise ServerUnreachable(self.url, f"{type(exc).__name__}: {exc}") from exc

    def _json(self, method: str, path: str, **kwargs) -> Any:
        status, data = self._request(method, path, **kwargs)
        if status >= 400:
            raise ComfyError(
                f"{method} {self.url}{path}: HTTP {status}: {data[:500].decode(errors='replace')}"
            )
        try:
            return json.loads(data) if data else None
        except ValueError as exc:
            raise ComfyError(f"{method} {self.url}{path}: the reply is not JSON (is this ComfyUI?)") from exc

    # -- API -----------------------------------------------------------------------------------

    def object_info(self, node_class: str | None = None) -> dict:
        """``GET /object_info``: every node class (or one) with its inputs and combo options."""
        return self._json(
            "GET", "/object_info" + (f"/{urllib.parse.quote(node_class)}" if node_class else "")
        )

    def upload_file(
        self,
        path: str | os.PathLike,
        subfolder: str = "",
        overwrite: bool = True,
        name: str | None = None,
        type: str = "input",
    ) -> str:
        """Upload a file (any type: images, meshes) into ComfyUI's ``input/<subfolder>``.

        Returns the name nodes refer to it by: ``"subfolder/name"``, or ``"name"`` without a
        subfolder. ``name`` renames the upload (default: the file's own name). Without
        ``overwrite`` ComfyUI keeps an existing file of that name and renames the upload.
        """
        path = Path(path)
        fields = {"subfolder": subfolder, "type": type, "overwrite": "true" if overwrite else "false"}
        body, headers = _multipart(fields, "image", name or path.name, path.read_bytes())
        reply = self._json("POST", "/upload/image", body=body, headers=headers)
        if not isinstance(reply, dict) or "name" not in reply:
            raise ComfyError(f"upload of {path.name} to {self.url}: unexpected reply {reply!r}")
        sub = reply.get("subfolder") or ""
        return f"{sub.strip('/')}/{reply['name']}" if sub else reply["name"]

    def upload_zip(self, path: str | os.PathLike) -> dict:
        """``POST /flashtex/upload_zip`` (the pack's route): an asset zip unpacked into
        ``input/3d/<stem>_<digest>/`` on the server.

        Returns ``{"name": "3d/<folder>/<mesh>", "meshes": [...], "files": n}``; ``name`` is what
        LoadMesh takes.

        Raises:
            UploadRefused: the server's words for a zip it will not unpack (an entry outside its
                folder, a link, a bomb, no mesh inside).
        """
        path = Path(path)
        body, headers = _multipart({}, "file", path.name, path.read_bytes(), "application/zip")
        status, data = self._request("POST", "/flashtex/upload_zip", body=body, headers=headers)
        try:
            reply = json.loads(data) if data else None
        except ValueError:
            reply = None
        if status == 404:
            raise ComfyError(f"{self.url} has no /flashtex/upload_zip: update the FlashTex pack there")
        if status == 400 and isinstance(reply, dict) and isinstance(reply.get("error"), str):
            raise UploadRefused(f"{self.url}: {reply['error']}")
        if status >= 400 or not isinstance(reply, dict) or not isinstance(reply.get("name"), str):
            raise ComfyError(f"upload of {path.name} to {self.url}: HTTP {status}: {data[:300]!r}")
        return reply

    def cleanup(self, files: list[str]) -> dict:
        """``POST /flashtex/cleanup`` (the pack's route): remove files a batch left here.

        ``files`` are ``input:<path>`` / ``output:<path>`` entries; the server removes only those
        inside ``input/3d`` and ``output/flashtex/batch``. Returns ``{"removed", "missing", "refused"}``.
        """
        reply = self._json("POST", "/flashtex/cleanup", json_body={"files": list(files)})
        if not isinstance(reply, dict):
            raise ComfyError(f"POST {self.url}/flashtex/cleanup: unexpected reply {reply!r}")
        return reply

    def queue(self, prompt_graph: dict, client_id: str | None = None, allow_partial: bool = False) -> str:
        """``POST /prompt``: queue an API-format graph; returns its prompt id.

        Raises:
            PromptRejected: HTTP 400 (with ComfyUI's ``error`` and ``node_errors``), or, unless
                ``allow_partial``, a graph ComfyUI queued with some outputs dropped for node errors
                (that prompt is removed from the queue again).
        """
        payload = {"prompt": prompt_graph, "client_id": client_id or uuid.uuid4().hex}
        status, data = self._request("POST", "/prompt", json_body=payload)
        try:
            body = json.loads(data) if data else {}
        except ValueError:
            body = {"error": data[:500].decode(errors="replace")}
        if status >= 400:
            if not isinstance(body, dict):
                body = {"error": body}
            raise PromptRejected(body.get("error", f"HTTP {status}"), body.get("node_errors"), status)
        prompt_id = body.get("prompt_id")
        if not prompt_id:
            raise ComfyError(f"POST {self.url}/prompt: no prompt_id in the reply {body!r}")
        if body.get("node_errors") and not allow_partial:
            self.cancel(prompt_id)
            raise PromptRejected(None, body["node_errors"], status)
        return prompt_id

    def queue_depth(self) -> int:
        """Prompts the server has queued or running (``exec_info.queue_remaining`` of ``GET /prompt``)."""
        body = self._json("GET", "/prompt", timeout=min(self.request_timeout, 10.0))
        try:
            return int(body["exec_info"]["queue_remaining"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ComfyError(f"GET {self.url}/prompt: no exec_info.queue_remaining in {body!r}") from exc

    def history(self, prompt_id: str) -> dict | None:
        """The history entry of a prompt (``prompt``, ``outputs``, ``status``), None while it is queued."""
        body = self._json("GET", f"/history/{urllib.parse.quote(prompt_id)}")
        return body.get(prompt_id) if isinstance(body, dict) else None

    def pending(self, prompt_id: str) -> bool:
        """Whether the prompt still waits in the server's queue (``GET /queue``), not yet running."""
        return prompt_id in self._queue_ids(("queue_pending",))

    def in_queue(self, prompt_id: str) -> bool:
        """Whether the prompt is running or waiting to run on the server."""
        return prompt_id in self._queue_ids(("queue_running", "queue_pending"))

    def _queue_ids(self, keys: tuple[str, ...]) -> set[str]:
        body = self._json("GET", "/queue", timeout=min(self.request_timeout, 10.0))
        items = [i for k in keys for i in (body.get(k, []) if isinstance(body, dict) else [])]
        return {item[1] for item in items if isinstance(item, list) and len(item) > 1}

    def folder_paths(self) -> dict[str, list[str]]:
        """``GET /internal/folder_paths``: where the server looks for each kind of model file
        (``{"checkpoints": ["/.../models/checkpoints", ...], ...}``); {} when it does not say."""
        try:
            body = self._json("GET", "/internal/folder_paths", timeout=min(self.request_timeout, 10.0))
        except ServerUnreachable:
            raise
        except ComfyError:
            return {}
        if not isinstance(body, dict):
            return {}
        return {str(k): [str(p) for p in v] for k, v in body.items() if isinstance(v, list)}

    def wait(
        self,
        prompt_id: str,
        timeout: float = 3600.0,
        poll: float = 0.5,
        on_status: Callable[[str], None] | None = None,
        status_every: float = 30.0,
    ) -> dict:
        """Poll ``/history`` until the prompt finishes; returns its history entry.

        ``timeout`` counts from when the prompt starts running: time spent waiting behind other
        prompts in the server's queue does not count. ``on_status`` gets a line ("queued",
        "running for 90 s") when the prompt starts and every ``status_every`` seconds after.

        Raises:
            ExecutionFailed: the prompt ended with ``execution_error`` / ``execution_interrupted``.
            PromptTimeout: not finished ``timeout`` seconds after it started (the prompt is left alone).
            ServerUnreachable: the server went away.
        """
        deadline = started_at = None
        t0 = time.monotonic()
        next_status = t0 + status_every

        def started() -> None:
            nonlocal deadline, started_at, next_status
            started_at = time.monotonic()
            deadline = started_at + timeout
            if on_status:
                on_status(f"running (waited {started_at - t0:.0f} s in the queue)")
            next_status = started_at + status_every

        while True:
            if deadline is None and not self.pending(prompt_id):
                started()
            if on_status and time.monotonic() >= next_status:
                if deadline is None:
                    on_status(f"still queued behind other prompts ({time.monotonic() - t0:.0f} s)")
                else:
                    on_status(f"running for {time.monotonic() - started_at:.0f} s")
                next_status += status_every
            entry = self.history(prompt_id)
            status = (entry or {}).get("status") or {}
            finished = entry and status.get("status_str") in ("success", "error")
            if finished and deadline is None:
                started()  # it started and ended between the queue poll and this one
            if entry and status.get("status_str") == "success" and status.get("completed", True):
                return entry
            if entry and status.get("status_str") == "error":
                errors = [
                    m[1]
                    for m in status.get("messages", [])
                    if isinstance(m, list | tuple)
                    and len(m) == 2
                    and m[0] in ("execution_error", "execution_interrupted")
                ]
                raise ExecutionFailed(prompt_id, errors[-1] if errors else {"message": json.dumps(status)})
            if deadline is not None and time.monotonic() >= deadline:
                raise PromptTimeout(f"prompt {prompt_id} on {self.url} did not finish in {timeout:.0f} s")
            left = poll if deadline is None else deadline - time.monotonic()
            time.sleep(max(0.0, min(poll, left)))

    def download(
        self, filename: str, subfolder: str = "", type: str = "output", dest: str | os.PathLike = "."
    ) -> Path:
        """``GET /view``: save a file of the server's output (or input/temp) folder to ``dest``.

        ``dest`` is a file path, or an existing folder to save under ``filename``. The file is
        written beside its final name first and renamed, so ``dest`` never holds half a file.
        """
        dest = Path(dest)
        if dest.is_dir():
            dest = dest / Path(filename).name
        dest.parent.mkdir(parents=True, exist_ok=True)
        part = dest.with_name(dest.name + f".part{os.getpid()}")
        params = {"filename": filename, "subfolder": subfolder, "type": type}
        where = f"{subfolder + '/' if subfolder else ''}{filename} ({type}) from {self.url}"
        try:
            resp = self._open("GET", "/view", params=params)
        except urllib.error.HTTPError as exc:
            with exc:
                raise ComfyError(f"download of {where}: HTTP {exc.code}") from exc
        try:
            length = resp.headers.get("Content-Length")
            got = 0
            with resp, open(part, "wb") as f:
                while True:
                    try:
                        block = resp.read(1 << 20)
                    except (OSError, http.client.HTTPException) as exc:
                        raise ServerUnreachable(self.url, f"download of {where} broke off: {exc}") from exc
                    if not block:
                        break
                    f.write(block)
                    got += len(block)
            # http.client's read(amt) ends quietly at a closed connection: count the bytes.
            if length is not None and length.isdigit() and got != int(length):
                raise ServerUnreachable(self.url, f"download of {where} broke off: {got} of {length} bytes")
            os.replace(part, dest)
        finally:
            part.unlink(missing_ok=True)
        return dest

    def interrupt(self, prompt_id: str | None = None) -> None:
        """``POST /interrupt``: stop the running prompt (only if it is ``prompt_id``, when given)."""
        self._json("POST", "/interrupt", json_body={"prompt_id": prompt_id} if prompt_id else {})

    def cancel(self, prompt_id: str) -> None:
        """Remove a prompt from the queue, or interrupt it if it is running; errors are ignored."""
        try:
            self._json("POST", "/queue", json_body={"delete": [prompt_id]})
            self.interrupt(prompt_id)
        except ComfyError:
            pass


def output_files(entry: dict, node_ids: list[str] | None = None, key: str = "3d") -> list[tuple[str, dict]]:
    """``(node id, {"filename", "subfolder", "type"})`` for each file a finished prompt's nodes
    reported under ``key`` in their UI output (``"3d"`` for ExportGLB, ``"images"`` for SaveImage)."""
    outputs = entry.get("outputs") or {}
    ids = node_ids if node_ids is not None else sorted(outputs, key=_node_sort_key)
    found = []
    for node_id in ids:
        for item in (outputs.get(node_id) or {}).get(key) or []:
            if isinstance(item, dict) and item.get("filename"):
                found.append((node_id, item))
    return found
