"""Texture many meshes through running ComfyUI servers: jobs files, workflow patching, scheduling.

``python -m flashtex queue JOBS --workflow API.json --server URL [--server URL2] --out DIR`` runs
one job per row of a jobs file; ``python -m flashtex texture MESH "PROMPT" -o OUT.glb`` runs one.
Each job uploads its mesh through the server's upload API, queues a patched copy of an
API-format workflow (:func:`patch_workflow`), waits for it through ``/history`` and downloads
the GLB of every ``FlashTexExportGLB`` node. ``DIR/manifest.json`` records every job, so a
re-run skips the finished ones.

Nothing here imports torch or ComfyUI: the client side only needs the standard library.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import io
import json
import os
import queue
import re
import sys
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .comfy_client import (
    DEFAULT_URL,
    ComfyClient,
    ComfyError,
    PromptTimeout,
    ServerUnreachable,
    output_files,
)
from .model_files import check_workflow, format_problems

# Same as flashtex.mesh.MESH_EXTENSIONS (a test checks), repeated so the client needs no torch.
MESH_EXTENSIONS = (".glb", ".gltf", ".obj", ".ply", ".stl")
DEFAULT_WORKFLOW = Path(__file__).resolve().parents[1] / "workflows" / "api" / "flashtex_relightable.json"
JOB_COLUMNS = ("mesh", "prompt", "seed", "negative")
UPLOAD_SUBFOLDER = "3d"
# How long to wait for a server that stopped answering (a restart loads models and custom nodes).
SERVER_GRACE_S = 300.0
MAX_SEED = 2**31 - 1  # the largest seed every target takes (the pack's nodes stop at 2^31 - 1)

POSITIVE_TITLE = "positive prompt"
NEGATIVE_TITLE = "negative prompt"
TEXT_INPUTS = ("text", "prompt", "value")  # CLIPTextEncode, FlashTexSDSOptimize, primitive strings
SEED_INPUTS = {
    "KSampler": ("seed",),
    "KSamplerAdvanced": ("noise_seed",),
    "FlashTexSDSOptimize": ("seed",),
    "FlashTexHashGridTexture": ("seed",),
}
LOAD_MESH = "FlashTexLoadMesh"
EXPORT_GLB = "FlashTexExportGLB"
OPTIMIZE = "FlashTexSDSOptimize"

Log = Callable[[str], None]


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


class JobsFileError(ValueError):
    """A jobs file with bad rows; the message lists every one with its line number."""


class WorkflowError(ValueError):
    """A workflow that is no API-format graph, or that has nowhere to put a job's values."""


# -- jobs --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """One mesh to texture: ``mesh`` is resolved (absolute); ``line`` is where the jobs file has it."""

    mesh: Path
    prompt: str
    seed: int | None = None
    negative: str = ""
    line: int = 0
    mesh_text: str = ""  # the mesh path as the jobs file wrote it

    @property
    def label(self) -> str:
        short = self.prompt if len(self.prompt) <= 40 else self.prompt[:37] + "..."
        return f'{self.mesh.name} "{short}"'


def load_jobs(path: str | os.PathLike) -> list[Job]:
    """Read a jobs file: CSV with header ``mesh,prompt[,seed][,negative]``, or a JSON list of
    objects with those keys. Mesh paths are relative to the jobs file's folder.

    An empty ``prompt`` keeps the workflow's own prompt text; an empty ``negative`` keeps its
    negative prompt; no ``seed`` keeps its seeds.

    Raises:
        JobsFileError: listing every bad row with its line number (and a missing/empty file).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise JobsFileError(f"cannot read the jobs file {path}: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise JobsFileError(f"{path} is not UTF-8 text: {exc}") from exc
    as_json = path.suffix.lower() == ".json" or (path.suffix.lower() != ".csv" and text.lstrip()[:1] == "[")
    rows = _json_rows(text, path) if as_json else _csv_rows(text, path)
    jobs, errors = [], []
    for line, row in rows:
        try:
            jobs.append(_job_from_row(row, line, path.parent))
        except ValueError as exc:
            errors.append(f"{path.name} line {line}: {exc}")
    if errors:
        raise JobsFileError(
            f"{len(errors)} bad job{'s' if len(errors) != 1 else ''} in {path}:\n  " + "\n  ".join(errors)
        )
    if not jobs:
        raise JobsFileError(f"{path} has no jobs")
    return jobs


def _csv_rows(text: str, path: Path) -> list[tuple[int, dict]]:
    reader = csv.reader(io.StringIO(text))
    header = None
    rows = []
    try:
        for cells in reader:
            if not any(c.strip() for c in cells):
                continue
            if header is None:
                header = [c.strip().lower() for c in cells]
                unknown = [c for c in header if c not in JOB_COLUMNS]
                missing = [c for c in ("mesh", "prompt") if c not in header]
                if unknown or missing or len(set(header)) != len(header):
                    raise JobsFileError(
                        f"{path.name} line {reader.line_num}: the header must be "
                        "mesh,prompt[,seed][,negative]"
                        + (f"; unknown column(s) {', '.join(unknown)}" if unknown else "")
                        + (f"; missing {', '.join(missing)}" if missing else "")
                    )
                continue
            if len(cells) > len(header):
                rows.append((reader.line_num, {"__error__": f"{len(cells)} cells for {len(header)} columns"}))
                continue
            rows.append((reader.line_num, dict(zip(header, cells, strict=False))))
    except csv.Error as exc:
        raise JobsFileError(f"{path.name} line {reader.line_num}: {exc}") from exc
    if header is None:
        raise JobsFileError(f"{path} is empty; it needs a header line mesh,prompt[,seed][,negative]")
    return rows


def _json_rows(text: str, path: Path) -> list[tuple[int, dict]]:
    """The items of a JSON list, each with the line it starts on."""
    decoder = json.JSONDecoder()
    ws = re.compile(r"\s*")

    def line_of(pos: int) -> int:
        return text.count("\n", 0, pos) + 1

    pos = ws.match(text, 0).end()
    if text[pos : pos + 1] != "[":
        raise JobsFileError(f"{path.name} line {line_of(pos)}: a JSON jobs file must be a list of objects")
    pos = ws.match(text, pos + 1).end()
    rows = []
    try:
        while text[pos : pos + 1] != "]":
            item, end = decoder.raw_decode(text, pos)
            rows.append((line_of(pos), item if isinstance(item, dict) else {"__error__": "not an object"}))
            pos = ws.match(text, end).end()
            if text[pos : pos + 1] == ",":
                pos = ws.match(text, pos + 1).end()
            elif text[pos : pos + 1] != "]":
                raise json.JSONDecodeError("expected ',' or ']'", text, pos)
    except json.JSONDecodeError as exc:
        raise JobsFileError(f"{path.name} line {exc.lineno}: invalid JSON: {exc.msg}") from exc
    if ws.match(text, pos + 1).end() != len(text):
        raise JobsFileError(f"{path.name} line {line_of(pos + 1)}: text after the end of the list")
    return rows


def _job_from_row(row: dict, line: int, base: Path) -> Job:
    if "__error__" in row:
        raise ValueError(row["__error__"])
    unknown = sorted(set(row) - set(JOB_COLUMNS))
    if unknown:
        raise ValueError(f"unknown key(s) {', '.join(unknown)}; allowed: {', '.join(JOB_COLUMNS)}")
    problems = []
    for key in ("mesh", "prompt", "negative"):
        if row.get(key) is not None and not isinstance(row[key], str):
            problems.append(f"{key} must be text, not {type(row[key]).__name__}")
    mesh_text = row.get("mesh") if isinstance(row.get("mesh"), str) else ""
    mesh_text = (mesh_text or "").strip()
    mesh = None
    if not mesh_text:
        problems.append("no mesh")
    else:
        mesh = Path(os.path.expanduser(mesh_text))
        mesh = (mesh if mesh.is_absolute() else base / mesh).resolve()
        if not mesh_text.lower().endswith(MESH_EXTENSIONS):
            problems.append(f"mesh {mesh_text!r} is not a {'/'.join(e[1:] for e in MESH_EXTENSIONS)} file")
        elif not mesh.is_file():
            problems.append(f"mesh {mesh_text!r} not found (looked for {mesh})")
    if "prompt" not in row:
        problems.append("no prompt key (give an empty prompt to keep the workflow's)")
    seed = row.get("seed")
    if isinstance(seed, str):
        seed = seed.strip() or None
        if seed is not None:
            try:
                seed = int(seed)
            except ValueError:
                problems.append(f"seed {row['seed']!r} is not a whole number")
                seed = None
    elif seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        problems.append(f"seed {seed!r} is not a whole number")
        seed = None
    if seed is not None and not 0 <= seed <= MAX_SEED:
        problems.append(f"seed {seed} is outside 0..{MAX_SEED}")
    if problems:
        raise ValueError("; ".join(problems))
    prompt = row.get("prompt") or ""
    negative = row.get("negative") or ""
    return Job(mesh, prompt.strip(), seed, negative.strip(), line, mesh_text)


# -- workflows ---------------------------------------------------------------------------------


def load_workflow(path: str | os.PathLike) -> dict:
    """Read an API-format workflow (ComfyUI's "Export (API)"): ``{node id: {class_type, inputs}}``.

    Raises:
        WorkflowError: unreadable, not JSON, a UI-format workflow, or nodes without a class_type.
    """
    path = Path(path)
    try:
        graph = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise WorkflowError(f"workflow {path} not found") from exc
    except OSError as exc:
        raise WorkflowError(f"cannot read the workflow {path}: {exc.strerror or exc}") from exc
    except ValueError as exc:
        raise WorkflowError(f"workflow {path} is not JSON: {exc}") from exc
    check_api_workflow(graph, str(path))
    return graph


def check_api_workflow(graph, source: str = "the workflow") -> None:
    """Raise :class:`WorkflowError` unless ``graph`` is an API-format graph with an ExportGLB node."""
    if isinstance(graph, dict) and isinstance(graph.get("nodes"), list) and "links" in graph:
        raise WorkflowError(
            f"{source} is a UI workflow; in ComfyUI use Workflow > Export (API) and pass that file"
        )
    if not isinstance(graph, dict) or not graph:
        raise WorkflowError(f"{source} is not an API-format workflow (an object of nodes by id)")
    bad = [
        str(k)
        for k, v in graph.items()
        if not (
            isinstance(v, dict) and isinstance(v.get("class_type"), str) and isinstance(v.get("inputs"), dict)
        )
    ]
    if bad:
        raise WorkflowError(f"{source}: node(s) {', '.join(bad)} lack class_type/inputs; is it API format?")
    if not any(n["class_type"] == EXPORT_GLB for n in graph.values()):
        raise WorkflowError(f"{source} has no {EXPORT_GLB} node, so no GLB would come back")
    if not any(n["class_type"] == LOAD_MESH for n in graph.values()):
        raise WorkflowError(f"{source} has no {LOAD_MESH} node to take the job's mesh")


def workflow_digest(graph: dict) -> str:
    """SHA-256 of the workflow's content (key order and formatting do not matter)."""
    return hashlib.sha256(json.dumps(graph, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def job_id(mesh_digest: str, prompt: str, seed: int | None, negative: str, workflow: dict | str) -> str:
    """A job's stable id (16 hex digits) from the mesh file's content digest, the prompt, seed,
    negative prompt and the workflow's content: the same job gets the same id on every run."""
    wf = workflow if isinstance(workflow, str) else workflow_digest(workflow)
    key = json.dumps([mesh_digest, prompt, seed, negative, wf], separators=(",", ":"))
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def _title(node: dict) -> str:
    return str((node.get("_meta") or {}).get("title") or "").strip().lower()


def _is_link(value) -> bool:
    return isinstance(value, list)


def _set_text(node: dict, inputs: tuple[str, ...]) -> str | None:
    """The first of ``inputs`` the node has as a literal value (not a link), or None."""
    for name in inputs:
        if name in node["inputs"] and not _is_link(node["inputs"][name]):
            return name
    return None


def patch_workflow(
    graph: dict, mesh_name: str, prompt: str, seed: int | None, negative: str, job_id: str
) -> dict:
    """A copy of an API-format ``graph`` set up for one job; ``graph`` itself is not changed.

    Rules:

    * every ``FlashTexLoadMesh`` node: ``mesh_file`` := ``mesh_name`` (the uploaded name);
    * prompt (when not empty): every node titled "Positive prompt" (``_meta.title``, case and
      surrounding spaces ignored) gets it in its ``text`` (CLIPTextEncode), ``prompt``
      (FlashTexSDSOptimize) or ``value`` (primitive string) input, the first of those it has
      as a value rather than a link; and every ``FlashTexSDSOptimize`` node with a ``prompt``
      input gets it. No such target is an error: title the prompt node "Positive prompt";
    * negative (when not empty): likewise for nodes titled "Negative prompt", and the
      ``negative_prompt``/``negative`` input of ``FlashTexSDSOptimize`` nodes;
    * seed (when given): the ``seed`` input of KSampler, FlashTexSDSOptimize and
      FlashTexHashGridTexture nodes and ``noise_seed`` of KSamplerAdvanced (not when linked);
      a seed with no target is an error;
    * every ``FlashTexExportGLB`` node: ``filename_prefix`` := ``flashtex/batch/<job_id>``.

    Raises:
        WorkflowError: when the job's prompt, negative prompt or seed has nowhere to go.
    """
    check_api_workflow(graph)
    g = copy.deepcopy(graph)
    targets = {"prompt": 0, "negative": 0, "seed": 0}
    for node in g.values():
        ct, title, inputs = node["class_type"], _title(node), node["inputs"]
        if ct == LOAD_MESH:
            inputs["mesh_file"] = mesh_name
        if ct == EXPORT_GLB:
            inputs["filename_prefix"] = f"flashtex/batch/{job_id}"
        if prompt:
            name = _set_text(node, TEXT_INPUTS) if title == POSITIVE_TITLE else None
            if name is None and ct == OPTIMIZE and _is_link(inputs.get("clip")):
                # SDSOptimize reads its prompt only with a CLIP connected (view prompts).
                name = _set_text(node, ("prompt",))
            if name is not None:
                inputs[name] = prompt
                targets["prompt"] += 1
        if negative:
            name = _set_text(node, TEXT_INPUTS) if title == NEGATIVE_TITLE else None
            if name is None and ct == OPTIMIZE:
                name = _set_text(node, ("negative_prompt", "negative"))
            if name is not None:
                inputs[name] = negative
                targets["negative"] += 1
        if seed is not None:
            for name in SEED_INPUTS.get(ct, ()):
                if name in inputs and not _is_link(inputs[name]):
                    inputs[name] = seed
                    targets["seed"] += 1
    if prompt and not targets["prompt"]:
        raise WorkflowError(
            "the job has a prompt but the workflow has nowhere to put it: give the prompt's text node "
            '(CLIPTextEncode or a String primitive) the title "Positive prompt" (right-click > Title) '
            "and export the workflow (API) again"
        )
    if negative and not targets["negative"]:
        raise WorkflowError(
            "the job has a negative prompt but the workflow has nowhere to put it: title the negative "
            'text node "Negative prompt" and export the workflow (API) again'
        )
    if seed is not None and not targets["seed"]:
        raise WorkflowError(
            "the job has a seed but the workflow has no seed input (KSampler, FlashTexSDSOptimize or "
            "FlashTexHashGridTexture with a seed value) to put it in"
        )
    return g


def export_nodes(graph: dict) -> list[str]:
    """Ids of the graph's FlashTexExportGLB nodes, in numeric order."""
    ids = [k for k, v in graph.items() if v.get("class_type") == EXPORT_GLB]
    return sorted(ids, key=lambda k: (0, int(k), "") if k.isdigit() else (1, 0, k))


# -- running one job ---------------------------------------------------------------------------


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(1 << 20):
            h.update(block)
    return h.hexdigest()


def upload_name(mesh: Path, digest: str) -> str:
    """The name a mesh is uploaded as: its stem (safe characters only) and 8 digest digits, so
    two different ``chair.obj`` files never overwrite each other on the server."""
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", mesh.stem).strip("._") or "mesh"
    return f"{stem[:60]}_{digest[:8]}{mesh.suffix.lower()}"


def output_names(job: Job, jid: str, node_files: list[tuple[str, dict]]) -> list[str]:
    """File names for a job's GLBs: ``<mesh-stem>_<id8>.glb``, then ``..._<node id>[_<k>].glb``."""
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", job.mesh.stem).strip("._") or "mesh"
    names, seen = [], set()
    for i, (node_id, _) in enumerate(node_files):
        name = f"{stem}_{jid[:8]}" if i == 0 else f"{stem}_{jid[:8]}_{node_id}"
        k = 1
        while name in seen:
            k += 1
            name = f"{stem}_{jid[:8]}_{node_id}_{k}"
        seen.add(name)
        names.append(name + ".glb")
    return names


@dataclass
class JobResult:
    prompt_id: str
    files: list[Path]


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
) -> JobResult:
    """Upload the job's mesh, queue the patched workflow, wait, and download every ExportGLB's GLB
    to the paths ``dest(node_files)`` returns. ComfyError subclasses report what went wrong;
    ``digest`` is the mesh file's SHA-256 when the caller has it already."""
    digest = digest or _file_digest(job.mesh)
    name = client.upload_file(job.mesh, subfolder=UPLOAD_SUBFOLDER, name=upload_name(job.mesh, digest))
    patched = patch_workflow(graph, name, job.prompt, job.seed, job.negative, jid)
    prompt_id = client.queue(patched, client_id)
    if on_queued:
        on_queued(prompt_id)
    try:
        entry = client.wait(prompt_id, timeout=timeout, poll=poll, on_status=on_status)
    except (PromptTimeout, KeyboardInterrupt):
        client.cancel(prompt_id)  # do not leave it running on the server
        raise
    node_files = output_files(entry, export_nodes(patched), key="3d")
    if not node_files:
        raise ComfyError(f"prompt {prompt_id} finished but no {EXPORT_GLB} node reported a GLB")
    paths = dest(node_files)
    for (_, item), path in zip(node_files, paths, strict=True):
        client.download(item["filename"], item.get("subfolder", ""), item.get("type", "output"), path)
    return JobResult(prompt_id, paths)


# -- the batch ---------------------------------------------------------------------------------


@dataclass
class _Server:
    client: ComfyClient
    in_flight: int = 0  # our jobs on it, from upload to download
    starting: int = 0  # of those, not yet queued there (the server's queue depth misses them)
    down_until: float = 0.0
    down_reason: str = ""
    unusable: str = ""  # why it gets no jobs at all (missing models, nodes)

    @property
    def url(self) -> str:
        return self.client.url


@dataclass
class _Task:
    job: Job
    jid: str
    digest: str
    attempts: int = 0
    last_server: _Server | None = None
    started: float = 0.0
    queued: bool = False  # the current attempt's prompt is in the server's queue


@dataclass
class BatchSummary:
    done: int = 0
    skipped: int = 0
    failed: int = 0
    total: int = 0
    failures: list[str] = field(default_factory=list)


class Manifest:
    """``DIR/manifest.json``: one record per job id, rewritten atomically on every change."""

    def __init__(self, path: Path, workflow: str) -> None:
        self.path = path
        self.data = {"version": 1, "workflow": workflow, "jobs": {}}
        if path.is_file():
            try:
                old = json.loads(path.read_text(encoding="utf-8"))
                if isinstance(old, dict) and isinstance(old.get("jobs"), dict):
                    self.data["jobs"] = old["jobs"]
            except (OSError, ValueError) as exc:
                raise ValueError(f"{path} is not a manifest this tool wrote ({exc}); move it away") from exc

    def get(self, jid: str) -> dict | None:
        return self.data["jobs"].get(jid)

    def is_done(self, jid: str) -> bool:
        rec = self.get(jid)
        outputs = (rec or {}).get("outputs") or []
        return bool(rec and rec.get("status") == "done" and outputs) and all(
            (self.path.parent / o).is_file() for o in outputs
        )

    def update(self, jid: str, **fields) -> None:
        self.data["jobs"].setdefault(jid, {}).update(fields)
        self.save()

    def save(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(self.data, indent=1, sort_keys=False) + "\n", encoding="utf-8")
        os.replace(tmp, self.path)


def run_batch(
    jobs_path: str | os.PathLike,
    workflow_path: str | os.PathLike,
    servers: list[str],
    out_dir: str | os.PathLike,
    retries: int = 1,
    timeout: float = 3600.0,
    max_in_flight: int = 2,
    poll: float = 0.5,
    log: Log = _stderr,
) -> BatchSummary:
    """Run every job of a jobs file over ``servers``; see the module docstring and ``queue --help``.

    Each job goes to the server with the smallest queue (its queue depth plus this run's jobs
    being uploaded to it), at most ``max_in_flight`` of this run's jobs per server. A failed
    attempt (ComfyUI error, refused prompt, server gone, timeout) is tried again up to
    ``retries`` times, on another server when one is free. ``out_dir/manifest.json`` is
    rewritten after every change; jobs recorded as done whose GLBs exist are skipped.

    Raises:
        JobsFileError, WorkflowError: bad inputs, before anything is queued.
        ComfyError: no server usable at the start.
    """
    if retries < 0 or max_in_flight < 1 or timeout <= 0:
        raise ValueError("--retries must be >= 0, --max-in-flight >= 1 and --timeout > 0")
    if not servers:
        raise ValueError("give at least one --server")
    t0 = time.monotonic()
    jobs = load_jobs(jobs_path)
    graph = load_workflow(workflow_path)
    wf_digest = workflow_digest(graph)
    out = Path(out_dir)
    manifest = Manifest(out / "manifest.json", str(workflow_path))

    tasks, seen, errors = [], {}, []
    for job in jobs:
        try:
            patch_workflow(graph, "mesh.glb", job.prompt, job.seed, job.negative, "0" * 16)
        except WorkflowError as exc:
            errors.append(f"line {job.line}: {exc}")
            continue
        digest = _file_digest(job.mesh)
        jid = job_id(digest, job.prompt, job.seed, job.negative, wf_digest)
        if jid in seen:
            log(f"line {job.line} repeats line {seen[jid]} (same mesh, prompt, seed, negative): done once")
            continue
        seen[jid] = job.line
        tasks.append(_Task(job, jid, digest))
    if errors:
        raise WorkflowError(f"the workflow {workflow_path} cannot take these jobs:\n  " + "\n  ".join(errors))

    summary = BatchSummary(total=len(tasks))
    todo = deque()
    for task in tasks:
        if manifest.is_done(task.jid):
            summary.skipped += 1
            done_before = out / manifest.get(task.jid)["outputs"][0]
            log(f"[{summary.skipped}/{summary.total}] skip {task.job.label}: done before -> {done_before}")
        else:
            todo.append(task)
    if todo:
        pool = _open_servers(servers, graph, log)
        _schedule(todo, pool, graph, manifest, summary, retries, timeout, max_in_flight, poll, log)
    secs = time.monotonic() - t0
    log(
        f"flashtex queue: {summary.done + summary.skipped}/{summary.total} done "
        f"({summary.skipped} skipped as done before), {summary.failed} failed, in {secs:.0f} s; "
        f"manifest {manifest.path}"
    )
    for line in summary.failures:
        log(f"  failed: {line}")
    return summary


def _open_servers(urls: list[str], graph: dict, log: Log) -> list[_Server]:
    """Clients for the servers, each checked once for the workflow's node classes and model files."""
    pool, unreachable = [], []
    for url in dict.fromkeys(urls):
        server = _Server(ComfyClient(url))
        try:
            info = server.client.object_info()
        except ServerUnreachable as exc:
            unreachable.append(str(exc))
            server.down_until, server.down_reason = time.monotonic() + 5.0, str(exc)
            log(f"warning: {exc}; it gets jobs once it answers")
            pool.append(server)
            continue
        problems = check_workflow(graph, info, skip={(LOAD_MESH, "mesh_file")})
        if problems:
            server.unusable = format_problems(problems, server.url)
            log(f"server {server.url} gets no jobs:\n{server.unusable}")
        pool.append(server)
    if all(s.unusable for s in pool):
        raise ComfyError("no server can run this workflow (see above)")
    if len(unreachable) == len(pool):
        raise ComfyError("no server answers:\n  " + "\n  ".join(unreachable))
    return pool


def _pick(pool: list[_Server], task: _Task, max_in_flight: int) -> _Server | None:
    """The free server with the least work; a retry prefers a server other than the last one."""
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
        key = (server is task.last_server, depth + server.starting, server.in_flight, i)
        if best_key is None or key < best_key:
            best, best_key = server, key
    return best


def _schedule(
    todo: deque,
    pool: list[_Server],
    graph: dict,
    manifest: Manifest,
    summary: BatchSummary,
    retries: int,
    timeout: float,
    max_in_flight: int,
    poll: float,
    log: Log,
) -> None:
    events: queue.Queue = queue.Queue()
    client_id = uuid.uuid4().hex
    out = manifest.path.parent
    active = 0
    all_down_since = None

    def worker(task: _Task, server: _Server) -> None:
        def dest(node_files):
            return [out / n for n in output_names(task.job, task.jid, node_files)]

        try:
            result = run_job(
                server.client,
                graph,
                task.job,
                task.jid,
                dest,
                timeout,
                client_id,
                poll,
                on_queued=lambda pid: events.put(("queued", task, server, pid)),
                digest=task.digest,
            )
            events.put(("done", task, server, result))
        except Exception as exc:  # noqa: BLE001 - every failure is reported in the manifest
            events.put(("failed", task, server, exc))

    def finish_line(word: str) -> str:
        return f"[{summary.done + summary.failed + summary.skipped}/{summary.total}] {word}"

    def failed(task: _Task, server: _Server | None, message: str) -> None:
        task.attempts += 1
        secs = time.monotonic() - task.started if task.started else 0.0
        where = f" on {server.url}" if server else ""
        if task.attempts <= retries:
            log(f"      retry {task.job.label}: attempt {task.attempts} failed{where}: {message}")
            manifest.update(task.jid, status="retrying", error=message, attempts=task.attempts)
            todo.append(task)
            return
        summary.failed += 1
        summary.failures.append(f"{task.job.label} (line {task.job.line}): {message}")
        manifest.update(
            task.jid, status="failed", error=message, attempts=task.attempts, seconds=round(secs, 1)
        )
        log(f"{finish_line('FAILED')} {task.job.label}{where} after {task.attempts} attempt(s): {message}")

    queued: dict[str, tuple[_Server, str]] = {}  # job id -> where its prompt is
    try:
        while todo or active:
            # Hand out jobs while some server has room.
            while todo:
                task = todo[0]
                server = _pick(pool, task, max_in_flight)
                if server is None:
                    break
                todo.popleft()
                all_down_since = None
                server.in_flight += 1
                server.starting += 1
                active += 1
                task.last_server, task.queued = server, False
                task.started = task.started or time.monotonic()
                manifest.update(
                    task.jid,
                    mesh=task.job.mesh_text or str(task.job.mesh),
                    prompt=task.job.prompt,
                    seed=task.job.seed,
                    negative=task.job.negative,
                    line=task.job.line,
                    status="running",
                    server=server.url,
                    prompt_id=None,
                    outputs=[],
                    output=None,
                    seconds=None,
                    error=None,
                    attempts=task.attempts,
                )
                threading.Thread(target=worker, args=(task, server), daemon=True).start()
            if todo and not active:
                # Nothing running and no server free: all are down (unusable ones never come back).
                now = time.monotonic()
                all_down_since = all_down_since or now
                if now - all_down_since > SERVER_GRACE_S:
                    reasons = "; ".join(dict.fromkeys(s.down_reason for s in pool if not s.unusable))
                    left = list(todo)
                    todo.clear()
                    for task in left:  # no retries without servers
                        task.attempts = max(task.attempts, retries)
                        failed(task, None, f"no server answers: {reasons}")
                    break
            try:
                kind, task, server, payload = events.get(timeout=0.5)
            except queue.Empty:
                continue
            if kind == "queued":
                task.queued = True
                server.starting -= 1
                queued[task.jid] = (server, payload)
                manifest.update(task.jid, prompt_id=payload)
                log(f"      queued {task.job.label} on {server.url} as {payload}")
                continue
            active -= 1
            server.in_flight -= 1
            queued.pop(task.jid, None)
            if not task.queued:
                server.starting -= 1
            if kind == "done":
                secs = time.monotonic() - task.started
                names = [os.path.relpath(p, out) for p in payload.files]
                summary.done += 1
                manifest.update(
                    task.jid,
                    status="done",
                    prompt_id=payload.prompt_id,
                    outputs=names,
                    output=names[0],
                    seconds=round(secs, 1),
                    error=None,
                    attempts=task.attempts + 1,
                )
                log(f"{finish_line('done')} {task.job.label} -> {out / names[0]} ({secs:.0f} s)")
            else:
                exc = payload
                if isinstance(exc, ServerUnreachable):
                    server.down_until, server.down_reason = time.monotonic() + 5.0, str(exc)
                message = str(exc) if isinstance(exc, ComfyError | ValueError | OSError) else repr(exc)
                failed(task, server, message)
    except KeyboardInterrupt:
        for jid, (server, prompt_id) in queued.items():  # do not leave this run's prompts behind
            server.client.cancel(prompt_id)
            manifest.update(jid, status="interrupted")
        raise


# -- one job: `texture` ------------------------------------------------------------------------


def run_texture(
    mesh: str | os.PathLike,
    prompt: str,
    output: str | os.PathLike,
    server: str = DEFAULT_URL,
    workflow: str | os.PathLike | None = None,
    seed: int | None = None,
    negative: str = "",
    timeout: float = 3600.0,
    log: Log = _stderr,
) -> Path:
    """Texture one mesh through a running ComfyUI and write its GLB to ``output``.

    The workflow (default: the bundled ``workflows/api/flashtex_relightable.json``) is checked
    against the server's ``/object_info`` first: every missing model file is reported at once
    with its models/ folder and where it is published.

    Raises:
        WorkflowError, ValueError: bad workflow or mesh; ComfyError: the server's refusal or error.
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
    if not mesh.name.lower().endswith(MESH_EXTENSIONS):
        raise ValueError(f"{mesh.name} is not a {'/'.join(e[1:] for e in MESH_EXTENSIONS)} file")
    job = Job(mesh, prompt.strip(), seed, negative.strip(), 0, str(mesh))
    patch_workflow(graph, "mesh.glb", job.prompt, job.seed, job.negative, "0" * 16)  # fail before uploading
    client = ComfyClient(server)
    problems = check_workflow(graph, client.object_info(), skip={(LOAD_MESH, "mesh_file")})
    if problems:
        raise WorkflowError(format_problems(problems, client.url))
    digest = _file_digest(mesh)
    jid = job_id(digest, job.prompt, job.seed, job.negative, graph)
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
