"""A batch: a jobs file run through a workflow into a folder with a manifest, on a backend.

:class:`Batch` reads the jobs file and the workflow, sets bad rows aside (reported in the
manifest and the summary; the good rows still run), skips jobs the manifest has done, and keeps
the manifest and the summary while a backend runs the rest: the local scheduler over one or more
ComfyUI servers (:func:`flashtex.client.local.run_batch`) or Ray actors each owning a server
(:func:`flashtex.client.ray_queue.run_ray_batch`). Both run each job with
:func:`flashtex.client.single_job.run_job` and report through the :class:`Batch`; this module
imports neither.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from ..core.paths import file_digest
from .http import ComfyError
from .jobs import BadRow, Job, read_jobs
from .manifest import BatchSummary, Manifest
from .names import DEFAULT_NAME, job_id, output_names, render_name
from .report import BatchProgress, Log, stderr_line
from .settings import resolve_settings
from .single_job import JobResult, is_permanent
from .workflow import WorkflowError, load_workflow, patch_workflow, workflow_digest


@dataclass
class Task:
    """One job of this run; ``earlier`` is ``(server URL, prompt id)`` of a prompt an earlier,
    interrupted run left for it."""

    job: Job
    jid: str
    digest: str
    earlier: tuple[str, str] | None = None
    attempts: int = 0
    started: float = 0.0
    name: str = ""  # the GLB's name without .glb (--name's template filled in)


class Batch:
    """The jobs of a run, with the manifest and summary every backend reports to."""

    def __init__(
        self,
        jobs_path: str | os.PathLike,
        workflow_path: str | os.PathLike,
        out_dir: str | os.PathLike,
        retries: int,
        log: Log = stderr_line,
        bar: bool | None = None,
        name: str = DEFAULT_NAME,
    ) -> None:
        self.t0 = time.monotonic()
        self.left: dict[str, set[str]] = {}  # server URL -> files this run left there (--cleanup)
        date = time.strftime("%Y%m%d")
        render_name(name, Path("mesh.glb"), 0, None, "0" * 16, date)  # a bad template: before anything
        self.retries = retries
        self.out = Path(out_dir)
        jobs, bad = read_jobs(jobs_path)
        self.graph = load_workflow(workflow_path)
        self.manifest = Manifest(self.out / "manifest.json", str(workflow_path))
        wf = workflow_digest(self.graph)
        self.tasks: list[Task] = []
        seen: dict[str, int] = {}
        for job in jobs:
            try:
                placeholders = {column: path.name for column, path in job.files}
                patch_workflow(
                    self.graph, "mesh.glb", job.prompt, job.seed, job.negative, "0" * 16, placeholders
                )
                digest = file_digest(job.mesh, whole=True)
                file_digests = tuple((column, file_digest(path, whole=True)) for column, path in job.files)
            except WorkflowError as exc:
                bad.append(_bad(job, f"the workflow cannot take this job: {exc}"))
                continue
            except OSError as exc:
                bad.append(_bad(job, f"a file of the job cannot be read: {exc.strerror or exc}"))
                continue
            jid = job_id(digest, job.prompt, job.seed, job.negative, wf, job.cells, file_digests)
            if jid in seen:
                log(f"line {job.line} repeats line {seen[jid]} (the same job): done once")
                continue
            seen[jid] = job.line
            base = render_name(name, job.mesh, job.line, job.seed, jid, date)
            self.tasks.append(Task(job, jid, digest, self.manifest.earlier_prompt(jid), name=base))
        _refuse_clashes(self.tasks, name)
        self.bad_rows: list[BadRow] = []
        self.summary = BatchSummary(total=len(self.tasks) + len(bad))
        self.progress = BatchProgress(self.summary.total, log, bar)
        self._add_bad_rows(bad)
        self.todo: list[Task] = []
        for task in self.tasks:
            if self.manifest.is_done(task.jid):
                self.summary.skipped += 1
                self.progress.advance()
                done_before = self.out / self.manifest.get(task.jid)["outputs"][0]
                self.line(f"{self._count()} skip {task.job.label}: done before -> {done_before}")
            else:
                self.todo.append(task)

    def check_settings(self, object_info: dict) -> None:
        """Check every job's ``Node.input`` cells against a server's ``/object_info``, before any
        is queued: a job with a bad cell becomes a bad row (one error per cell), the others get
        their settings."""
        keep, bad = [], []
        for task in self.todo:
            settings, errors = resolve_settings(self.graph, object_info, task.job.cells)
            if errors:
                bad.append(_bad(task.job, "; ".join(errors)))
                self.tasks.remove(task)
                continue
            task.job = replace(task.job, settings=settings)
            keep.append(task)
        self.todo = keep
        if bad:
            self._add_bad_rows(bad)

    def _add_bad_rows(self, bad: list[BadRow]) -> None:
        """Record rows that cannot run: the manifest (the run's rows, in line order), the
        summary and a line each."""
        bad = sorted(bad, key=lambda r: r.line)
        self.bad_rows = sorted([*self.bad_rows, *bad], key=lambda r: r.line)
        self.manifest.set_bad_rows(self.bad_rows)
        self.summary.bad_rows += len(bad)
        for row in bad:
            self.summary.failures.append(f"{row.label} (line {row.line}): {row.error}")
            self.progress.advance()
            self.line(f"{self._count()} BAD ROW line {row.line} {row.label}: {row.error}")

    def line(self, text: str) -> None:
        self.progress.line(text)

    def _count(self) -> str:
        s = self.summary
        return f"[{s.finished + s.bad_rows}/{s.total}]"

    def dest(self, task: Task, node_ids: list[str]) -> list[Path]:
        """Where a job's GLBs go (one per ExportGLB output, in ``node_ids`` order)."""
        return [self.out / n for n in output_names(task.name, node_ids)]

    def started(self, task: Task, server: str, prompt_id: str | None = None) -> None:
        """An attempt begins on ``server``; ``prompt_id`` when it follows an earlier run's prompt
        (kept, so a run killed again before it is followed can still pick it up)."""
        task.started = task.started or time.monotonic()
        job = task.job
        self.manifest.update(
            task.jid,
            mesh=job.mesh_text or str(job.mesh),
            prompt=job.prompt,
            seed=job.seed,
            negative=job.negative,
            line=job.line,
            status="running",
            server=server,
            prompt_id=prompt_id,
            outputs=[],
            output=None,
            seconds=None,
            error=None,
            attempts=task.attempts,
        )

    def queued(self, task: Task, server: str, prompt_id: str, picked_up: bool = False) -> None:
        self.manifest.update(task.jid, server=server, prompt_id=prompt_id)
        how = "picked up its earlier prompt" if picked_up else "queued"
        self.line(f"      {how} {task.job.label} on {server} as {prompt_id}")

    def left_on(self, server: str) -> Callable[[str], None]:
        """A callback recording a file a job leaves on ``server`` (``run_job``'s ``on_left``)."""
        return self.left.setdefault(server, set()).add

    def done(self, task: Task, result: JobResult) -> None:
        secs = time.monotonic() - task.started
        names = [os.path.relpath(p, self.out) for p in result.files]
        self.summary.done += 1
        self.manifest.update(
            task.jid,
            status="done",
            row=task.job.line,
            prompt_id=result.prompt_id,
            outputs=names,
            output=names[0],
            server_files=result.server_files,
            seconds=round(secs, 1),
            error=None,
            attempts=task.attempts + 1,
        )
        self.progress.advance()
        self.line(f"{self._count()} done {task.job.label} -> {self.out / names[0]} ({secs:.0f} s)")

    def failed(self, task: Task, server: str | None, exc: BaseException | str, retry: bool = True) -> bool:
        """Record a failed attempt; True when the job should be tried again (the caller does).

        No retry for a failure a retry cannot change (:func:`is_permanent`), nor past the retries."""
        task.attempts += 1
        message = exc if isinstance(exc, str) else _message(exc)
        permanent = not isinstance(exc, str) and is_permanent(exc)
        where = f" on {server}" if server else ""
        if retry and not permanent and task.attempts <= self.retries:
            self.line(f"      retry {task.job.label}: attempt {task.attempts} failed{where}: {message}")
            self.manifest.update(task.jid, status="retrying", error=message, attempts=task.attempts)
            return True
        secs = time.monotonic() - task.started if task.started else 0.0
        self.summary.failed += 1
        self.summary.failures.append(f"{task.job.label} (line {task.job.line}): {message}")
        self.manifest.update(
            task.jid, status="failed", error=message, attempts=task.attempts, seconds=round(secs, 1)
        )
        self.progress.advance()
        why = " (not retried: the same input fails the same way)" if permanent and self.retries else ""
        self.line(
            f"{self._count()} FAILED {task.job.label}{where} after {task.attempts} attempt(s): {message}{why}"
        )
        return False

    def interrupted(self) -> None:
        """The run was stopped (Ctrl-C): no job stays marked running."""
        ids = self.manifest.mark_interrupted()
        self.progress.close()
        if ids:
            stderr_line(
                f"flashtex queue: interrupted; {len(ids)} job(s) marked interrupted in {self.manifest.path}"
            )

    def clean_up(self, cleaners: dict) -> None:
        """Ask each server to remove what this run left there (``--cleanup``); ``cleaners`` maps a
        server URL to a callable taking the file list (a client's ``cleanup``)."""
        for url, files in sorted(self.left.items()):
            clean = cleaners.get(url)
            if clean is None or not files:
                continue
            try:
                reply = clean(sorted(files))
            except ComfyError as exc:
                self.line(f"cleanup on {url} failed: {exc}")
                continue
            removed, missing, refused = (len(reply.get(k, [])) for k in ("removed", "missing", "refused"))
            self.line(
                f"cleanup on {url}: removed {removed} file(s), {missing} already gone, {refused} refused"
            )

    def finish(self) -> BatchSummary:
        self.progress.close()
        s = self.summary
        secs = time.monotonic() - self.t0
        self.line(
            f"flashtex queue: {s.done + s.skipped}/{s.total} done ({s.skipped} skipped as done before), "
            f"{s.failed} failed, {s.bad_rows} bad row(s), in {secs:.0f} s; manifest {self.manifest.path}"
        )
        for text in s.failures:
            self.line(f"  failed: {text}")
        return s


def _bad(job: Job, error: str) -> BadRow:
    return BadRow(job.line, job.mesh_text or str(job.mesh), job.prompt, error)


def _message(exc: BaseException) -> str:
    return str(exc) if isinstance(exc, ComfyError | ValueError | OSError) else repr(exc)


def _refuse_clashes(tasks: list[Task], template: str) -> None:
    """Two jobs of a run may not write one file: refused before anything is queued."""
    by_name: dict[str, list[int]] = {}
    for task in tasks:
        by_name.setdefault(task.name.lower(), []).append(task.job.line)
    clashes = [
        f"lines {', '.join(map(str, lines))} -> {name}.glb"
        for name, lines in by_name.items()
        if len(lines) > 1
    ]
    if clashes:
        raise ValueError(
            f"--name {template!r} gives several jobs the same file ({'; '.join(clashes)}); add a field that "
            "tells them apart, such as {row} or {job}"
        )
