"""One job through one ComfyUI server: upload the mesh, queue the patched workflow, follow it,
download its GLBs. The ``texture`` command, the local queue and the Ray workers all run this."""

from __future__ import annotations

import math
import threading
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..core.paths import file_digest
from .http import (
    ComfyClient,
    ComfyError,
    ExecutionFailed,
    PromptRejected,
    PromptTimeout,
    UploadRefused,
    output_files,
)
from .jobs import Job
from .names import upload_name
from .progress import ProgressFeed
from .settings import apply_settings
from .workflow import EXPORT_GLB, WorkflowError, export_nodes, patch_workflow

UPLOAD_SUBFOLDER = "3d"
# Exceptions the pack's nodes raise for bad input (library ValueErrors keep their type): the
# same input fails the same way on any server, so such a job is not tried again.
_INPUT_EXCEPTIONS = ("ValueError", "MeshError", "MemoryBudgetError", "PathError", "TypeError")


@dataclass
class JobResult:
    prompt_id: str
    files: list[Path]
    picked_up: bool = False  # the prompt was an earlier run's, still on the server
    # What the job left on the server: "input:<path>" uploads, "output:<path>" GLBs (--cleanup).
    server_files: list[str] = field(default_factory=list)


class Uploads:
    """A run's uploads: each file goes to each server once, whatever number of jobs use it.

    Jobs of one mesh share its upload name (content-addressed), so two of them in flight on one
    server would upload it at the same time, and ComfyUI rewriting the file under the other
    job's LoadMesh let that one read it half written ("has no triangle faces"). Here the first
    job uploads and the others wait for it; a failed upload is tried again by the next job.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._done: dict[tuple[str, str], tuple[threading.Lock, list[str]]] = {}

    def upload(self, client: ComfyClient, path: Path, name: str) -> str:
        """The name LoadMesh takes for ``path`` uploaded to ``client``'s server as ``name``; an
        asset ``.zip`` is unpacked there (``POST /flashtex/upload_zip``) and its mesh named."""
        with self._lock:
            lock, result = self._done.setdefault((client.url, name), (threading.Lock(), []))
        with lock:
            if not result:
                if path.suffix.lower() == ".zip":
                    result.append(client.upload_zip(path)["name"])
                else:
                    result.append(client.upload_file(path, subfolder=UPLOAD_SUBFOLDER, name=name))
            return result[0]


def left_entry(path: Path, name: str) -> str:
    """The cleanup entry of an upload: the file, or for a zip the folder it was unpacked into.

    >>> left_entry(Path("chair.zip"), "3d/chair_0123abcd/scene/chair.gltf")
    'input:3d/chair_0123abcd/'
    """
    if path.suffix.lower() == ".zip":
        return "input:" + "/".join(name.split("/")[:2]) + "/"
    return f"input:{name}"


def is_permanent(exc: BaseException) -> bool:
    """Whether a job's failure would happen again on a retry: a workflow the server refuses (node
    errors: bad values, a missing model), a node that raised on its input (a junk or NaN mesh),
    a workflow with nowhere to put the job's values. A server that went away, a timeout, an
    out-of-memory or an interrupted prompt may go another way next time."""
    if isinstance(exc, PromptRejected | WorkflowError | UploadRefused):
        return True
    if isinstance(exc, ExecutionFailed):
        return str(exc.details.get("exception_type") or "") in _INPUT_EXCEPTIONS
    return False


def run_job(
    client: ComfyClient,
    graph: dict,
    job: Job,
    jid: str,
    dest: Callable[[list[tuple[str, dict]]], list[Path]],
    timeout: float,
    client_id: str,
    poll: float = 0.5,
    on_queued: Callable[[str], None] | None = None,
    digest: str | None = None,
    on_status: Callable[[str], None] | None = None,
    earlier_prompt: str | None = None,
    on_left: Callable[[str], None] | None = None,
    uploads: Uploads | None = None,
) -> JobResult:
    """Upload the job's mesh (and its reference, cameras and environment files), queue the patched
    workflow, wait, and download every ExportGLB's GLB
    to the paths ``dest(node_files)`` returns.

    ``digest`` is the mesh file's SHA-256 when the caller has it already. ``earlier_prompt`` is
    the id of this job's prompt from an earlier run on this server: when the server still has it
    (finished, running or queued) that prompt is followed instead of queueing the job again.
    ``on_status`` gets progress lines: the running node and its step, from ComfyUI's websocket.
    ``on_left`` gets each file the job leaves on the server as it does (``input:<path>`` for the
    upload, ``output:<path>`` for a GLB), failed jobs' uploads included (``--cleanup``).
    ``uploads``: the run's :class:`Uploads`, when jobs run side by side (one upload per file).

    Raises:
        ComfyError: its subclasses say what went wrong (see :func:`is_permanent`).
        WorkflowError: the workflow has nowhere to put the job's values.
    """
    # ComfyUI keeps one websocket per client id: each job gets its own, or two jobs in flight on
    # one server would take each other's progress messages.
    client_id = f"{client_id}-{uuid.uuid4().hex[:12]}"
    # Patching changes input values only: the graph's node ids, types and titles name progress.
    feed = (
        ProgressFeed.open(client.url, client_id, graph, on_status, access=client.access)
        if on_status
        else None
    )
    try:
        prompt_id = _earlier(client, earlier_prompt)
        picked_up = prompt_id is not None
        left: list[str] = []

        def leave(entry: str) -> None:
            left.append(entry)
            if on_left:
                on_left(entry)

        if prompt_id is None:
            uploads = uploads or Uploads()
            digest = digest or file_digest(job.mesh, whole=True)
            name = uploads.upload(client, job.mesh, upload_name(job.mesh, digest))
            leave(left_entry(job.mesh, name))
            files = {}
            for column, path in job.files:
                files[column] = uploads.upload(client, path, upload_name(path, file_digest(path, whole=True)))
                leave(f"input:{files[column]}")
            patched = apply_settings(
                patch_workflow(graph, name, job.prompt, job.seed, job.negative, jid, files), job.settings
            )
            prompt_id = client.queue(patched, client_id)
        if on_queued:
            on_queued(prompt_id)
        if feed:
            feed.follow(prompt_id)
        try:
            # With the websocket's node and step lines, the timer lines of wait() are noise.
            every = math.inf if feed else 30.0
            entry = client.wait(
                prompt_id, timeout=timeout, poll=poll, on_status=on_status, status_every=every
            )
        except (PromptTimeout, KeyboardInterrupt):
            client.cancel(prompt_id)  # do not leave it running on the server
            raise
    finally:
        if feed:
            feed.close()
    node_files = output_files(entry, export_nodes(graph), key="3d")
    if not node_files:
        raise ComfyError(f"prompt {prompt_id} finished but no {EXPORT_GLB} node reported a GLB")
    paths = dest(node_files)
    for (_, item), path in zip(node_files, paths, strict=True):
        client.download(item["filename"], item.get("subfolder", ""), item.get("type", "output"), path)
        if item.get("type", "output") == "output":
            leave(f"output:{item.get('subfolder', '').strip('/')}/{item['filename']}".replace(":/", ":"))
    return JobResult(prompt_id, paths, picked_up, left)


def _earlier(client: ComfyClient, prompt_id: str | None) -> str | None:
    """``prompt_id`` when the server still has it: finished well, running or waiting to run."""
    if not prompt_id:
        return None
    entry = client.history(prompt_id)
    if entry is not None:
        status = (entry.get("status") or {}).get("status_str")
        return prompt_id if status == "success" else None
    return prompt_id if client.in_queue(prompt_id) else None
