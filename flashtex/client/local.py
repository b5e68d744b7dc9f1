"""The local backend: a batch's jobs over running ComfyUI servers, a thread per job in flight.

:func:`run_batch` is its entry point (``python -m flashtex queue``): it makes the
:class:`~flashtex.client.batch.Batch` and hands its jobs to :func:`run_local`.

Each job goes to the free server with the shortest queue (its queue depth plus this run's jobs
being uploaded to it); a retry prefers another server. A server that stops answering gets no
jobs until it answers again; with none answering for :data:`SERVER_GRACE_S` the rest fail.
"""

from __future__ import annotations

import os
import queue
import threading
import time
import uuid
from collections import deque
from dataclasses import dataclass

from .batch import Batch, Task
from .http import AccessRefused, ComfyClient, ComfyError, ServerAccess, ServerUnreachable
from .manifest import BatchSummary
from .model_files import check_workflow, format_problems
from .names import DEFAULT_NAME
from .report import Log, stderr_line
from .single_job import Uploads, run_job
from .workflow import UPLOADED_INPUTS

# How long to wait for a server that stopped answering (a restart loads models and custom nodes).
SERVER_GRACE_S = 300.0


@dataclass
class _Server:
    client: ComfyClient
    in_flight: int = 0  # our jobs on it, from upload to download
    starting: int = 0  # of those, not yet queued there (the server's queue depth misses them)
    down_until: float = 0.0
    down_reason: str = ""
    unusable: str = ""  # why it gets no jobs at all (missing models, nodes)
    info: dict | None = None  # its /object_info, once read

    @property
    def url(self) -> str:
        return self.client.url


def open_servers(urls: list[str], graph: dict, log, access: ServerAccess | None = None) -> list[_Server]:
    """Clients for the servers, each checked once for the workflow's node classes and model files."""
    pool, unreachable = [], []
    for url in dict.fromkeys(urls):
        server = _Server(ComfyClient(url, access=access))
        try:
            info = server.client.object_info()
        except AccessRefused:
            raise  # credentials are the run's, not one server's: no point in going on
        except ServerUnreachable as exc:
            unreachable.append(str(exc))
            server.down_until, server.down_reason = time.monotonic() + 5.0, str(exc)
            log(f"warning: {exc}; it gets jobs once it answers")
            pool.append(server)
            continue
        server.info = info
        problems = check_workflow(graph, info, skip=set(UPLOADED_INPUTS))
        if problems:
            server.unusable = format_problems(problems, server.url, server.client.folder_paths())
            log(f"server {server.url} gets no jobs:\n{server.unusable}")
        pool.append(server)
    if all(s.unusable for s in pool):
        raise ComfyError("no server can run this workflow (see above)")
    if len(unreachable) == len(pool):
        raise ComfyError("no server answers:\n  " + "\n  ".join(unreachable))
    return pool


def _pick(pool: list[_Server], last: _Server | None, max_in_flight: int) -> _Server | None:
    """The free server with the least work; a retry prefers a server other than ``last``."""
    now = time.monotonic()
    best, best_key = None, None
    for i, server in enumerate(pool):
        if server.unusable or server.in_flight >= max_in_flight or server.down_until > now:
            continue
        try:
            depth = server.client.queue_depth()
        except ComfyError as exc:
            server.down_until, server.down_reason = time.monotonic() + 5.0, str(exc)
            continue
        key = (server is last, depth + server.starting, server.in_flight, i)
        if best_key is None or key < best_key:
            best, best_key = server, key
    return best


def _earlier_first(pool: list[_Server], task: Task) -> _Server | None:
    """The server an interrupted run left this job's prompt on, when it is in the pool."""
    if task.earlier is None:
        return None
    url = ComfyClient(task.earlier[0]).url
    now = time.monotonic()
    return next((s for s in pool if s.url == url and not s.unusable and s.down_until <= now), None)


def run_local(
    batch: Batch,
    urls: list[str],
    timeout: float,
    max_in_flight: int,
    poll: float,
    access: ServerAccess | None = None,
    cleanup: bool = False,
) -> None:
    """Run ``batch.todo`` over the servers at ``urls``; every outcome is reported to ``batch``.
    With ``cleanup``, each server then removes what this run left on it (uploads, GLBs)."""
    pool = open_servers(urls, batch.graph, batch.line, access)
    uploads = Uploads()
    batch.check_settings(next(s.info for s in pool if s.info is not None and not s.unusable))
    events: queue.Queue = queue.Queue()
    client_id = uuid.uuid4().hex
    todo = deque(batch.todo)
    last: dict[str, _Server] = {}  # job id -> the server of its last attempt
    queued: dict[str, tuple[_Server, str]] = {}  # job id -> where its prompt is
    active = 0
    all_down_since = None

    def worker(task: Task, server: _Server, earlier: str | None) -> None:
        try:
            result = run_job(
                server.client,
                batch.graph,
                task.job,
                task.jid,
                lambda node_files: batch.dest(task, [n for n, _ in node_files]),
                timeout,
                client_id,
                poll,
                on_queued=lambda pid: events.put(("queued", task, server, (pid, pid == earlier))),
                digest=task.digest,
                on_status=lambda line: batch.line(f"      {task.job.label}: {line}"),
                earlier_prompt=earlier,
                on_left=batch.left_on(server.url),
                uploads=uploads,
            )
            events.put(("done", task, server, result))
        except Exception as exc:  # noqa: BLE001 - every failure is reported in the manifest
            events.put(("failed", task, server, exc))

    try:
        while todo or active:
            while todo:  # hand out jobs while some server has room
                task = todo[0]
                earlier_server = _earlier_first(pool, task) if task.attempts == 0 else None
                server = earlier_server or _pick(pool, last.get(task.jid), max_in_flight)
                if server is None:
                    break
                todo.popleft()
                all_down_since = None
                server.in_flight += 1
                server.starting += 1
                active += 1
                last[task.jid] = server
                earlier = task.earlier[1] if earlier_server is not None else None
                batch.started(task, server.url, earlier)
                threading.Thread(target=worker, args=(task, server, earlier), daemon=True).start()
            if todo and not active:
                # Nothing running and no server free: all are down (unusable ones never come back).
                now = time.monotonic()
                all_down_since = all_down_since or now
                if now - all_down_since > SERVER_GRACE_S:
                    reasons = "; ".join(dict.fromkeys(s.down_reason for s in pool if not s.unusable))
                    while todo:  # no retries without servers
                        batch.failed(todo.popleft(), None, f"no server answers: {reasons}", retry=False)
                    break
            try:
                kind, task, server, payload = events.get(timeout=0.5)
            except queue.Empty:
                continue
            if kind == "queued":
                server.starting -= 1
                prompt_id, picked_up = payload
                queued[task.jid] = (server, prompt_id)
                batch.queued(task, server.url, prompt_id, picked_up)
                continue
            active -= 1
            server.in_flight -= 1
            if queued.pop(task.jid, None) is None:
                server.starting -= 1
            if kind == "done":
                batch.done(task, payload)
            else:
                if isinstance(payload, ServerUnreachable):
                    server.down_until, server.down_reason = time.monotonic() + 5.0, str(payload)
                if batch.failed(task, server.url, payload):
                    todo.append(task)
    except KeyboardInterrupt:
        for server, prompt_id in queued.values():  # do not leave this run's prompts behind
            server.client.cancel(prompt_id)
        raise
    if cleanup:
        batch.clean_up({s.url: s.client.cleanup for s in pool})


def run_batch(
    jobs_path: str | os.PathLike,
    workflow_path: str | os.PathLike,
    servers: list[str],
    out_dir: str | os.PathLike,
    retries: int = 1,
    timeout: float = 3600.0,
    max_in_flight: int = 2,
    poll: float = 0.5,
    log: Log = stderr_line,
    access: ServerAccess | None = None,
    name: str = DEFAULT_NAME,
    cleanup: bool = False,
) -> BatchSummary:
    """Run every job of a jobs file over running ComfyUI ``servers`` (the local scheduler).

    Each job goes to the server with the smallest queue, at most ``max_in_flight`` of this
    run's jobs per server. A failed attempt (server gone, timeout, out of memory) is tried again
    up to ``retries`` times, on another server when one is free; a failure a retry cannot change
    (the server refused the workflow, a node refused its input) is not. Bad rows of the jobs
    file are reported and the others run. ``out_dir/manifest.json`` is rewritten after every
    change; jobs recorded as done whose GLBs exist are skipped, and a job whose prompt an
    interrupted run left on a server is picked up there. ``name``: the GLBs' name template
    (:func:`~flashtex.client.names.render_name`); ``cleanup``: remove this run's uploads and
    GLBs from the servers at the end.

    Raises:
        JobsFileError, WorkflowError: a jobs file or workflow that is unusable as a whole.
        ComfyError: no server usable at the start.
    """
    if retries < 0 or max_in_flight < 1 or timeout <= 0:
        raise ValueError("--retries must be >= 0, --max-in-flight >= 1 and --timeout > 0")
    if not servers:
        raise ValueError("give at least one --server")
    # ``access`` (headers, a token) reaches servers behind a proxy; it is never logged.
    batch = Batch(jobs_path, workflow_path, out_dir, retries, log, name=name)
    try:
        if batch.todo:
            run_local(batch, servers, timeout, max_in_flight, poll, access, cleanup)
    except KeyboardInterrupt:
        batch.interrupted()
        raise
    return batch.finish()
