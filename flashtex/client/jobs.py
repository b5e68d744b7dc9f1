"""Jobs files: one row a mesh to texture, with its prompt, seed and negative prompt."""

from __future__ import annotations

import csv
import io
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..mesh.header import UPLOAD_EXTENSIONS
from .settings import Setting, split_key

FILE_COLUMNS = {
    "reference": (".png", ".jpg", ".jpeg", ".webp"),  # a sheet of views, cut as the workflow says
    "cameras": (".json", ".glb", ".gltf"),  # the rig the views were made at
    "environment": (".hdr", ".exr"),  # a lat-long environment light
}
JOB_COLUMNS = ("mesh", "prompt", "seed", "negative", *FILE_COLUMNS)
MAX_SEED = 2**31 - 1  # the largest seed every target takes (the pack's nodes stop at 2^31 - 1)


class JobsFileError(ValueError):
    """A file that is no jobs file (or, from :func:`load_jobs`, has bad rows); the message says
    where, with line numbers."""


def short_label(mesh_name: str, prompt: str) -> str:
    """``mesh.obj "the prompt"``, the prompt cut to 40 characters: how progress lines name a job."""
    short = prompt if len(prompt) <= 40 else prompt[:37] + "..."
    return f'{mesh_name} "{short}"'


@dataclass(frozen=True)
class Job:
    """One mesh to texture: ``mesh`` is resolved (absolute); ``line`` is where the jobs file has it."""

    mesh: Path
    prompt: str
    seed: int | None = None
    negative: str = ""
    line: int = 0
    mesh_text: str = ""  # the mesh path as the jobs file wrote it
    cells: tuple[tuple[str, Any], ...] = ()  # ("Node.input", value) columns, as the file gives them
    settings: tuple[Setting, ...] = ()  # the cells checked against a server (Batch.check_settings)
    files: tuple[tuple[str, Path], ...] = ()  # (column, resolved path) of reference, cameras, environment

    @property
    def label(self) -> str:
        return short_label(self.mesh.name, self.prompt)


@dataclass(frozen=True)
class BadRow:
    """A jobs-file row that cannot run: its line, what it gave as mesh and prompt, and why."""

    line: int
    mesh_text: str
    prompt: str
    error: str

    @property
    def label(self) -> str:
        return short_label(Path(self.mesh_text).name or "(no mesh)", self.prompt)


def read_jobs(path: str | os.PathLike) -> tuple[list[Job], list[BadRow]]:
    """Read a jobs file: CSV with header ``mesh[,prompt][,seed][,negative][,reference][,cameras]
    [,environment][,Node.input...]``, or a JSON list of objects with those keys. File paths are
    relative to the jobs file's folder.

    ``reference`` is a sheet of the mesh's views (PNG/JPEG/WebP, alpha the mask), ``cameras`` the
    rig they were made at (cameras.json, or a glTF with cameras), ``environment`` an .hdr/.exr
    light; each is uploaded with the job and wired into the workflow (:func:`patch_workflow`).

    No or an empty ``prompt`` keeps the workflow's own prompt text (a workflow without one needs
    none); an empty ``negative`` keeps its negative prompt; no ``seed`` keeps its seeds. A column
    ``Node.input`` (``LoadMesh.up_axis``, ``SDSOptimize.iterations``, ``12.resolution``) sets that
    widget for the row (:mod:`flashtex.client.settings`; checked against a server later).

    A row that cannot become a job (no mesh, a missing or unreadable mesh file, a bad seed) is
    returned as a :class:`BadRow`, so a batch
    runs its good rows and reports the bad ones.

    Returns:
        ``(jobs, bad_rows)``, each in file order.

    Raises:
        JobsFileError: a file that is no jobs file at all (unreadable, not UTF-8, a bad header,
            invalid JSON), or one without a single row.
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
    jobs, bad = [], []
    for line, row in rows:
        try:
            jobs.append(_job_from_row(row, line, path.parent))
        except ValueError as exc:
            bad.append(BadRow(line, _text(row.get("mesh")), _text(row.get("prompt")), str(exc)))
    if not jobs and not bad:
        raise JobsFileError(f"{path} has no jobs")
    return jobs, bad


def load_jobs(path: str | os.PathLike) -> list[Job]:
    """The jobs of a jobs file (see :func:`read_jobs`), all of its rows good.

    Raises:
        JobsFileError: listing every bad row with its line number (and a missing/empty file).
    """
    jobs, bad = read_jobs(path)
    path = Path(path)
    if bad:
        errors = [f"{path.name} line {row.line}: {row.error}" for row in bad]
        raise JobsFileError(
            f"{len(errors)} bad job{'s' if len(errors) != 1 else ''} in {path}:\n  " + "\n  ".join(errors)
        )
    return jobs


def _text(value) -> str:
    return value.strip() if isinstance(value, str) else ""


def _csv_rows(text: str, path: Path) -> list[tuple[int, dict]]:
    reader = csv.reader(io.StringIO(text))
    header = None
    rows = []
    try:
        for cells in reader:
            if not any(c.strip() for c in cells):
                continue
            if header is None:
                # The job columns in any case; a Node.input column as written (input names are exact).
                header = [c.strip().lower() if c.strip().lower() in JOB_COLUMNS else c.strip() for c in cells]
                unknown = [c for c in header if c not in JOB_COLUMNS and split_key(c) is None]
                missing = [c for c in ("mesh",) if c not in header]
                if unknown or missing or len(set(header)) != len(header):
                    raise JobsFileError(
                        f"{path.name} line {reader.line_num}: the header must be "
                        "mesh[,prompt][,seed][,negative][,reference][,cameras][,environment][,Node.input...]"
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
        raise JobsFileError(f"{path} is empty; it needs a header line mesh[,prompt][,seed][,negative]")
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


def _job_file(
    column: str, text: str, suffixes: tuple[str, ...], base: Path, problems: list[str]
) -> Path | None:
    """The file a cell names (relative to ``base``), or None with the reason added to ``problems``."""
    path = Path(os.path.expanduser(text))
    path = (path if path.is_absolute() else base / path).resolve()
    if not text.lower().endswith(suffixes):
        problems.append(f"{column} {text!r} is not a {'/'.join(e[1:] for e in suffixes)} file")
    elif not path.is_file():
        problems.append(f"{column} {text!r} not found (looked for {path})")
    elif not os.access(path, os.R_OK):
        problems.append(f"{column} {text!r} cannot be read (permissions of {path})")
    else:
        return path
    return None


def _job_from_row(row: dict, line: int, base: Path) -> Job:
    if "__error__" in row:
        raise ValueError(row["__error__"])
    unknown = sorted(k for k in set(row) - set(JOB_COLUMNS) if not isinstance(k, str) or split_key(k) is None)
    if unknown:
        allowed = ", ".join(JOB_COLUMNS)
        raise ValueError(f"unknown key(s) {', '.join(unknown)}; allowed: {allowed} and Node.input settings")
    problems = []
    cells = tuple((k, v) for k, v in row.items() if k not in JOB_COLUMNS)
    for key, value in cells:
        if value is not None and not isinstance(value, (str, int, float, bool)):
            problems.append(f"{key} must be text, a number or true/false, not {type(value).__name__}")
    for key in ("mesh", "prompt", "negative", *FILE_COLUMNS):
        if row.get(key) is not None and not isinstance(row[key], str):
            problems.append(f"{key} must be text, not {type(row[key]).__name__}")
    mesh_text = row.get("mesh").strip() if isinstance(row.get("mesh"), str) else ""
    mesh = None
    if not mesh_text:
        problems.append("no mesh")
    else:
        mesh = _job_file("mesh", mesh_text, UPLOAD_EXTENSIONS, base, problems)
    files = []
    for column, suffixes in FILE_COLUMNS.items():
        text = row.get(column).strip() if isinstance(row.get(column), str) else ""
        path = _job_file(column, text, suffixes, base, problems) if text else None
        if path is not None:
            files.append((column, path))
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
    return Job(mesh, prompt.strip(), seed, negative.strip(), line, mesh_text, cells, files=tuple(files))
