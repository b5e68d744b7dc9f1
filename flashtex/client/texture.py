"""``python -m flashtex texture MESH PROMPT -o OUT.glb``: one mesh through a running ComfyUI."""

from __future__ import annotations

import os
import time
import uuid
from dataclasses import replace
from pathlib import Path

from ..core.paths import file_digest
from ..mesh.header import UPLOAD_EXTENSIONS
from .http import DEFAULT_URL, ComfyClient, ServerAccess
from .jobs import FILE_COLUMNS, Job
from .model_files import check_workflow, format_problems
from .names import job_id
from .report import Log, stderr_line
from .settings import resolve_settings, split_key
from .single_job import run_job
from .workflow import DEFAULT_WORKFLOW, UPLOADED_INPUTS, WorkflowError, load_workflow, patch_workflow


def run_texture(
    mesh: str | os.PathLike,
    prompt: str,
    output: str | os.PathLike,
    server: str = DEFAULT_URL,
    workflow: str | os.PathLike | None = None,
    seed: int | None = None,
    negative: str = "",
    timeout: float = 3600.0,
    log: Log = stderr_line,
    access: ServerAccess | None = None,
    settings: list[str] | None = None,
    files: dict[str, str | os.PathLike] | None = None,
) -> Path:
    """Texture one mesh through a running ComfyUI and write its GLB to ``output``.

    The workflow (default: the bundled ``workflows/api/flashtex_relightable.json``) is checked
    against the server's ``/object_info`` first: every missing model file is reported at once
    with the server's own folder for it and where it is published. While it runs, the running
    node and its step are logged.

    Raises:
        WorkflowError, ValueError: bad workflow or mesh; ComfyError: the server's refusal or error
            (:class:`~flashtex.client.http.AccessRefused` for missing or refused credentials).

    ``access``: headers (a token) and a CA bundle for a server behind a TLS proxy. ``settings``:
    ``Node.input=value`` texts (``--set``), checked against the server's ``/object_info``.
    ``files``: the job's other files by column (``reference``, ``cameras``, ``environment``:
    :data:`flashtex.client.jobs.FILE_COLUMNS`), uploaded with the mesh and wired in.
    """
    t0 = time.monotonic()
    if workflow is None:
        if not DEFAULT_WORKFLOW.is_file():
            raise WorkflowError(
                f"the bundled workflow {DEFAULT_WORKFLOW} is missing; pass --workflow with an API-format "
                "workflow (ComfyUI: Workflow > Export (API))"
            )
        workflow = DEFAULT_WORKFLOW
    graph = load_workflow(workflow)
    mesh = Path(mesh).expanduser().resolve()
    if not mesh.is_file():
        raise ValueError(f"mesh {mesh} not found")
    if not mesh.name.lower().endswith(UPLOAD_EXTENSIONS):
        raise ValueError(f"{mesh.name} is not a {'/'.join(e[1:] for e in UPLOAD_EXTENSIONS)} file")
    cells = []
    for text in settings or []:
        key, eq, value = text.partition("=")
        if not eq or split_key(key) is None:
            raise ValueError(f"--set {text!r}: give it as Node.input=value (for example LoadMesh.up_axis=+Z)")
        cells.append((key.strip(), value))
    given = []
    for column, path in (files or {}).items():
        if path is None:
            continue
        path = Path(path).expanduser().resolve()
        suffixes = FILE_COLUMNS[column]
        if not path.is_file():
            raise ValueError(f"--{column} {path} not found")
        if not path.name.lower().endswith(suffixes):
            raise ValueError(f"--{column} {path.name} is not a {'/'.join(e[1:] for e in suffixes)} file")
        given.append((column, path))
    job = Job(mesh, prompt.strip(), seed, negative.strip(), 0, str(mesh), tuple(cells), files=tuple(given))
    placeholders = {column: path.name for column, path in job.files}
    patch_workflow(
        graph, "mesh.glb", job.prompt, job.seed, job.negative, "0" * 16, placeholders
    )  # fail early
    client = ComfyClient(server, access=access)
    info = client.object_info()
    problems = check_workflow(graph, info, skip=set(UPLOADED_INPUTS))
    if problems:
        raise WorkflowError(format_problems(problems, client.url, client.folder_paths()))
    resolved, errors = resolve_settings(graph, info, job.cells)
    if errors:
        raise ValueError("--set: " + "; ".join(errors))
    job = replace(job, settings=resolved)
    digest = file_digest(mesh, whole=True)
    file_digests = tuple((column, file_digest(path, whole=True)) for column, path in job.files)
    jid = job_id(digest, job.prompt, job.seed, job.negative, graph, job.cells, file_digests)
    output = Path(output)

    def dest(node_files):
        extra = [
            output.with_name(f"{output.stem}_{node_id}{output.suffix or '.glb'}") for node_id, _ in node_files
        ]
        return [output, *extra[1:]]

    log(f"texturing {job.label} on {client.url} (job {jid})")
    result = run_job(
        client,
        graph,
        job,
        jid,
        dest,
        timeout,
        uuid.uuid4().hex,
        on_queued=lambda pid: log(f"  queued as {pid}; waiting"),
        digest=digest,
        on_status=lambda line: log(f"  {line}"),
    )
    log(f"done -> {', '.join(map(str, result.files))} ({time.monotonic() - t0:.0f} s)")
    return result.files[0]
