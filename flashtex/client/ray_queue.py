"""The Ray backend of ``python -m flashtex queue --ray``: one actor per GPU, each owning a ComfyUI.

Each :class:`ComfyWorker` actor starts a ComfyUI server with this pack on its own node (on
127.0.0.1, so nothing of it is reachable from outside the node), or attaches to a server URL it
is given, and runs jobs with the same :func:`~flashtex.client.single_job.run_job` as the local
client. The mesh travels to the actor and the GLBs come back through Ray's object store (or
are written straight into ``--out`` when every node mounts it). The driver hands each free actor
the next job and writes the manifest, so a re-run resumes as it does locally.

Faults are Ray's to handle, within bounds: when an actor's ComfyUI dies the actor exits, Ray
restarts it (``max_restarts``; its constructor starts a fresh server) and runs the job again
(``max_task_retries``); a lost node's actors are restarted elsewhere the same way. A failure
that may go another way on a second try (a timeout, out of memory) is retried by Ray too
(``retry_exceptions``); one that cannot (the server refused the input) comes back at once.

Ray is an optional dependency (``python -m pip install "ray>=2.40"``); nothing here imports it at
module level.
"""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
import threading
import time
import uuid
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

from ..core.budget import format_bytes
from ..core.paths import write_file_atomic
from .batch import Batch, Task
from .http import ComfyClient, ComfyError, ServerAccess
from .jobs import Job
from .model_files import check_workflow, format_problems
from .names import DEFAULT_NAME, output_names
from .report import Log, stderr_line
from .server import PACK_ROOT, ComfyProcess
from .single_job import JobResult, is_permanent, run_job
from .sizing import workers_for_memory, workflow_peak_bytes
from .workflow import UPLOADED_INPUTS

INSTALL_HINT = (
    "--ray needs Ray on this machine and every node: python -m pip install 'ray>=2.40' (ComfyUI's Python)"
)


def import_ray():
    """The ``ray`` module; RuntimeError with the install command when it is missing."""
    # Each worker's progress lines as they come, not folded into "[repeated 5x across cluster]"
    # (read when ray is imported).
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError(INSTALL_HINT) from exc
    return ray


# How often Ray restarts one worker (a fresh ComfyUI each time) before it is given up.
MAX_RESTARTS = 5


class RetryableJobError(RuntimeError):
    """A job failed in a way a second attempt may not (timeout, out of memory, interrupted)."""


class ComfyWorker:
    """One ComfyUI server and the jobs run on it; the body of a Ray actor (see :func:`worker_class`).

    ``url``: attach to that running server; otherwise start one from ``comfyui`` (a folder,
    default :func:`~flashtex.client.server.find_comfyui`), ``--cpu`` when ``cpu``.
    """

    def __init__(
        self,
        index: int,
        comfyui: str | None,
        url: str | None,
        cpu: bool,
        timeout_s: float,
        access: ServerAccess | None = None,
    ) -> None:
        self.index = index
        self.server = None
        if url is None:
            self.server = ComfyProcess(comfyui, args=("--cpu",) if cpu else (), die_with_parent=True)
            self.server.start(timeout_s)
            url = self.server.url
        self.client = ComfyClient(url, access=access)
        self.client_id = uuid.uuid4().hex
        self.node = _node_ip()

    def info(self) -> dict:
        """Where this worker runs: ``{"index", "node", "url", "pid", "server_pid"}``."""
        return {
            "index": self.index,
            "node": self.node,
            "url": self.client.url,
            "pid": os.getpid(),
            "server_pid": self.server.pid if self.server else None,
        }

    def check(self, graph: dict) -> str:
        """What this server lacks for the workflow (node classes, model files), "" when nothing."""
        problems = check_workflow(graph, self.client.object_info(), skip=set(UPLOADED_INPUTS))
        return format_problems(problems, self.client.url, self.client.folder_paths()) if problems else ""

    def object_info(self) -> dict:
        """The server's ``/object_info`` (the driver checks the jobs' settings against it)."""
        return self.client.object_info()

    def run(
        self, graph: dict, job: dict, mesh: bytes, jid: str, digest: str, timeout: float, out: str | None
    ) -> dict:
        """Run one job; ``job`` has the :class:`~flashtex.client.jobs.Job` fields (mesh: its name;
        files: ``(column, name, bytes)`` of its reference, cameras and environment).

        Returns ``{"prompt_id", "files": [(name, bytes or None)], "error", "worker"}``: GLB
        bytes, or None for files written into ``out`` (a folder every node mounts). A failure a
        retry cannot change comes back as ``error``; others raise for Ray to retry.
        """
        label = Job(Path(job["mesh"]), job["prompt"]).label
        with tempfile.TemporaryDirectory(prefix="flashtex-ray-") as tmp:
            mesh_path = Path(tmp) / Path(job["mesh"]).name
            mesh_path.write_bytes(mesh)
            local = Job(mesh_path, job["prompt"], job["seed"], job["negative"], job["line"], job["mesh"])
            files = []
            for k, (column, name, data) in enumerate(job.get("files", ())):
                (Path(tmp) / str(k)).mkdir()
                path = Path(tmp) / str(k) / Path(name).name
                path.write_bytes(data)
                files.append((column, path))
            local = replace(
                local, settings=tuple(tuple(s) for s in job.get("settings", ())), files=tuple(files)
            )
            folder = Path(out) if out else Path(tmp) / "out"

            def dest(node_files):
                return [folder / n for n in output_names(job["name"], [n for n, _ in node_files])]

            try:
                result = run_job(
                    self.client,
                    graph,
                    local,
                    jid,
                    dest,
                    timeout,
                    self.client_id,
                    digest=digest,
                    on_status=lambda line: _say(f"{label}: {line}"),
                )
            except Exception as exc:  # noqa: BLE001 - sorted below: permanent, server lost, retryable
                if is_permanent(exc):
                    return {"prompt_id": None, "files": [], "error": str(exc), "worker": self.info()}
                if self.server is not None and not self.server.alive():
                    # The server died: end this actor so Ray restarts it (a fresh server) and
                    # runs the job again there.
                    _say(f"{label}: ComfyUI at {self.client.url} died; restarting this worker")
                    os._exit(1)
                message = str(exc) if isinstance(exc, ComfyError | ValueError | OSError) else repr(exc)
                raise RetryableJobError(message) from None
            files = [(p.name, None if out else p.read_bytes()) for p in result.files]
        reply = {"prompt_id": result.prompt_id, "files": files, "error": None, "worker": self.info()}
        return {**reply, "server_files": result.server_files}

    def cleanup(self, files: list[str]) -> dict:
        """Remove files jobs of this run left on this worker's server (``--cleanup``)."""
        return self.client.cleanup(files)


def _remote_cleanup(ray, actor):
    return lambda files: ray.get(actor.cleanup.remote(files))


def _say(line: str) -> None:
    """A worker's line: Ray forwards its stderr to the driver's, after the driver's own lines."""
    stderr_line(line)


def _node_ip() -> str:
    try:
        import ray

        return ray.util.get_node_ip_address()
    except Exception:  # noqa: BLE001 - only for reports
        return "?"


def worker_class(ray, num_gpus: float, num_cpus: float, retries: int, memory: int | None = None):
    """:class:`ComfyWorker` as a Ray actor class with its resources and fault settings: a job is
    run again ``retries`` times, a worker restarted up to :data:`MAX_RESTARTS` times in a run;
    ``memory`` bytes reserved (Ray's ``memory`` resource), so Ray never packs more workers on a
    node than its memory holds."""
    options = {"num_gpus": num_gpus, "num_cpus": num_cpus, "max_restarts": MAX_RESTARTS}
    if memory:
        options["memory"] = int(memory)
    return ray.remote(max_task_retries=retries, **options)(ComfyWorker)


def run_ray_batch(
    jobs_path: str | os.PathLike,
    workflow_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    address: str | None = None,
    workers: int | None = None,
    comfyui: str | None = None,
    cpu: bool = False,
    shared_out: bool = False,
    retries: int = 1,
    timeout: float = 3600.0,
    urls: list[str] | None = None,
    start_timeout: float = 300.0,
    log: Log = stderr_line,
    access: ServerAccess | None = None,
    name: str = DEFAULT_NAME,
    cleanup: bool = False,
):
    """Run a jobs file on Ray; see the module docstring and ``queue --help``.

    ``address`` as ``ray.init`` takes it (None: a local cluster of this machine). ``workers``
    actors (default: one per GPU of the cluster; without GPUs, as many as each node's memory holds
    at the workflow's estimated peak, :mod:`flashtex.client.sizing`, at most one per CPU); with ``urls``
    one actor per URL, attached to that running server. ``retries`` bounds Ray's retries of a
    job; a worker is restarted up to :data:`MAX_RESTARTS` times, then given up (its jobs go to
    the others; with none left the rest fail).

    Returns:
        The :class:`~flashtex.client.manifest.BatchSummary`.
    """
    ray = import_ray()
    if retries < 0 or timeout <= 0 or (workers is not None and workers < 1):
        raise ValueError("--retries must be >= 0, --timeout > 0 and --workers >= 1")
    batch = Batch(jobs_path, workflow_path, out_dir, retries, log, name=name)
    started_here = not ray.is_initialized()
    if started_here:
        # Workers import the pack from where the driver has it, whether installed or a checkout.
        path = os.pathsep.join(p for p in (str(PACK_ROOT), os.environ.get("PYTHONPATH")) if p)
        ray.init(address=address, runtime_env={"env_vars": {"PYTHONPATH": path}}, log_to_driver=True)
    actors = []
    try:
        if batch.todo:
            actors = _start_workers(ray, batch, workers, comfyui, cpu, retries, urls, start_timeout, access)
            _dispatch(ray, batch, actors, timeout, str(batch.out.resolve()) if shared_out else None)
            if cleanup:
                cleaners = {f"ray worker {k}": _remote_cleanup(ray, a) for k, a in enumerate(actors)}
                batch.clean_up(cleaners)
    except KeyboardInterrupt:
        batch.interrupted()
        raise
    finally:
        for actor in actors:
            ray.kill(actor, no_restart=True)
        if started_here:
            ray.shutdown()
    return batch.finish()


def _start_workers(
    ray, batch: Batch, workers, comfyui, cpu, retries, urls, start_timeout, access=None
) -> list:
    resources = ray.cluster_resources()
    gpus = int(resources.get("GPU", 0))
    nodes = [n.get("Resources", {}) for n in ray.nodes() if n.get("Alive")]
    node_memory = [int(r.get("memory", 0)) for r in nodes]
    peak = workflow_peak_bytes(batch.graph)
    # Reserve the estimate, but never more than the largest node has: such a worker could not start.
    memory = None if urls else min(peak, max(node_memory, default=0) or peak)
    if urls:
        count = len(urls)
    elif workers:
        count = workers
    elif gpus and not cpu:
        count = gpus
    else:  # CPU workers: as many as the nodes' memory holds, never one per core blindly
        count = workers_for_memory(node_memory, peak, [int(r.get("CPU", 1)) for r in nodes])
    cls = worker_class(
        ray, 1 if gpus and not cpu and not urls else 0, 1 if not gpus or cpu else 0, retries, memory
    )
    sized = f", {format_bytes(memory)} of memory each (the workflow's estimated peak)" if memory else ""
    batch.line(f"ray: starting {count} worker(s) on {resources.get('CPU', 0):.0f} CPU / {gpus} GPU{sized}")
    t0 = time.monotonic()
    actors = [
        cls.remote(
            i, comfyui, urls[i] if urls else None, cpu or not gpus, start_timeout, access if urls else None
        )
        for i in range(count)
    ]
    infos = ray.get([a.info.remote() for a in actors])
    problems = ray.get([a.check.remote(batch.graph) for a in actors])
    for info, problem in zip(infos, problems, strict=True):
        batch.line(f"ray: worker {info['index']} on {info['node']}: ComfyUI {info['url']}")
        if problem:
            raise ComfyError(f"worker {info['index']} cannot run this workflow:\n{problem}")
    batch.line(f"ray: {count} worker(s) ready in {time.monotonic() - t0:.0f} s")
    batch.check_settings(ray.get(actors[0].object_info.remote()))
    return actors


def _dispatch(ray, batch: Batch, actors: list, timeout: float, shared_out: str | None) -> None:
    """Give each free actor the next job until every job has an outcome."""
    with _sigint_flag() as interrupted:
        _dispatch_until_done(ray, batch, actors, timeout, shared_out, interrupted)


@contextlib.contextmanager
def _sigint_flag() -> Iterator[threading.Event]:
    """An event Ctrl-C sets, for the dispatch loop to raise KeyboardInterrupt itself: raised by
    Python's own handler it can land inside Ray's calls, which do not always let it through."""
    event = threading.Event()
    try:
        old = signal.signal(signal.SIGINT, lambda *_: event.set())
    except ValueError:  # not the main thread: Ctrl-C is the caller's to handle
        yield event
        return
    try:
        yield event
    finally:
        signal.signal(signal.SIGINT, old)


def _dispatch_until_done(ray, batch: Batch, actors: list, timeout: float, shared_out, interrupted) -> None:
    todo = list(batch.todo)
    free = list(range(len(actors)))
    running: dict = {}  # object ref -> (task, actor index)
    retry_on = (RetryableJobError,)
    dead: set[int] = set()
    while todo or running:
        while todo and free:
            task, k = todo.pop(0), free.pop(0)
            job = task.job
            fields = {
                "mesh": job.mesh_text or job.mesh.name,
                "prompt": job.prompt,
                "seed": job.seed,
                "negative": job.negative,
                "line": job.line,
                "settings": [list(s) for s in job.settings],
                "name": task.name,
            }
            batch.started(task, f"ray worker {k}")
            try:
                mesh = job.mesh.read_bytes()
                # The job's other files travel with it, as the mesh does.
                fields["files"] = [(column, path.name, path.read_bytes()) for column, path in job.files]
            except OSError as exc:  # moved or removed since the batch began
                batch.failed(
                    task,
                    None,
                    f"{exc.filename or job.mesh} cannot be read: {exc.strerror or exc}",
                    retry=False,
                )
                free.append(k)
                continue
            run = actors[k].run.options(retry_exceptions=retry_on)
            ref = run.remote(batch.graph, fields, mesh, task.jid, task.digest, timeout, shared_out)
            running[ref] = (task, k)
        ready, _ = ray.wait(list(running), num_returns=1, timeout=0.5)
        if interrupted.is_set():
            raise KeyboardInterrupt
        if not ready:
            continue
        task, k = running.pop(ready[0])
        try:
            reply = ray.get(ready[0])
        except Exception as exc:  # noqa: BLE001 - Ray's retries are spent: the job failed
            batch.failed(task, f"ray worker {k}", _ray_message(exc), retry=False)
            if isinstance(exc, ray.exceptions.ActorDiedError):  # its restarts are spent too
                batch.line(f"ray: worker {k} is gone for good ({len(actors) - len(dead) - 1} left)")
                dead.add(k)
                if len(dead) == len(actors):
                    for left in todo:
                        batch.failed(left, None, "every Ray worker is gone (see above)", retry=False)
                    return
                continue
            free.append(k)
            continue
        free.append(k)
        _finish(batch, task, k, reply)


def _finish(batch: Batch, task: Task, k: int, reply: dict) -> None:
    worker = reply["worker"]
    where = f"ray worker {k} ({worker['node']}, {worker['url']})"
    batch.manifest.update(task.jid, server=where, prompt_id=reply["prompt_id"])
    if reply["error"]:
        batch.failed(
            task, where, f"{reply['error']} (not retried: the same input fails the same way)", retry=False
        )
        return
    paths = []
    for name, data in reply["files"]:
        path = batch.out / name
        if data is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_file_atomic(path, data)
        paths.append(path)
    for entry in reply.get("server_files", []):
        batch.left_on(f"ray worker {worker['index']}")(entry)
    batch.done(task, JobResult(reply["prompt_id"], paths, server_files=reply.get("server_files", [])))


def _ray_message(exc: BaseException) -> str:
    cause = getattr(exc, "cause", None)
    if cause is not None:
        return str(cause)
    return f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1] if str(exc).strip() else ''}"
