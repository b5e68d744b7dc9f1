"""Job ids and the file names a job's mesh is uploaded as and its GLBs are saved as."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

from .workflow import workflow_digest

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def safe_stem(path: Path) -> str:
    """The file's stem with every run of characters other than ``A-Za-z0-9._-`` made one ``_``.

    >>> safe_stem(Path("my chair (v2).obj"))
    'my_chair_v2'
    """
    return _UNSAFE.sub("_", path.stem).strip("._") or "mesh"


def job_id(
    mesh_digest: str,
    prompt: str,
    seed: int | None,
    negative: str,
    workflow: dict | str,
    cells: tuple = (),
    files: tuple = (),
) -> str:
    """A job's stable id (16 hex digits) from the mesh file's content digest, the prompt, seed,
    negative prompt, the workflow's content and the row's ``Node.input`` cells (none: the id
    jobs had before settings existed) and the content digests of its other files (``(column,
    digest)`` pairs: another sheet is another job): the same job gets the same id on every run."""
    wf = workflow if isinstance(workflow, str) else workflow_digest(workflow)
    parts = [mesh_digest, prompt, seed, negative, wf]
    if cells:
        parts.append(
            sorted([str(k), str(v).strip()] for k, v in cells if str(v if v is not None else "").strip())
        )
    if files:
        parts.append(sorted([str(k), str(d)] for k, d in files))
    key = json.dumps(parts, separators=(",", ":"))
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def upload_name(mesh: Path, digest: str) -> str:
    """The name a mesh is uploaded as: its stem (safe characters only) and 8 digest digits, so
    two different ``chair.obj`` files never overwrite each other on the server."""
    return f"{safe_stem(mesh)[:60]}_{digest[:8]}{mesh.suffix.lower()}"


DEFAULT_NAME = "{stem}_{job}"
NAME_FIELDS = ("stem", "row", "seed", "job", "date")
_SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,150}")


def render_name(template: str, mesh: Path, row: int, seed: int | None, jid: str, date: str) -> str:
    """A job's GLB name (without ``.glb``) from ``--name``'s template.

    Fields: ``{stem}`` the mesh file's stem (safe characters), ``{row}`` its line in the jobs
    file, ``{seed}`` its seed (``wf`` when the workflow's own are kept), ``{job}`` 8 digits of
    its id, ``{date}`` the run's start as YYYYMMDD.

    Raises:
        ValueError: an unknown field, or a name that is not a safe file name (letters, digits,
            ``._-``, starting with a letter or digit, no folders).

    >>> render_name("{stem}-{row}-s{seed}", Path("my chair.obj"), 3, 7, "ab" * 8, "20261219")
    'my_chair-3-s7'
    """
    fields = {"stem": safe_stem(mesh), "row": row, "seed": "wf" if seed is None else seed, "job": jid[:8]}
    try:
        name = template.format(date=date, **fields)
    except (KeyError, IndexError, ValueError) as exc:
        raise ValueError(
            f"--name {template!r}: {exc!s} is not a field; use "
            + ", ".join("{" + f + "}" for f in NAME_FIELDS)
        ) from None
    if not _SAFE_NAME.fullmatch(name) or ".." in name:
        raise ValueError(
            f"--name {template!r} gives {name!r}, not a safe file name (letters, digits, ._- and no folders)"
        )
    return name


def output_names(base: str, node_ids: list[str]) -> list[str]:
    """File names for a job's GLBs, one per ExportGLB output in ``node_ids`` order:
    ``<base>.glb``, then ``<base>_<node id>[_<k>].glb`` (``base`` from :func:`render_name`)."""
    names, seen = [], set()
    for i, node_id in enumerate(node_ids):
        name = base if i == 0 else f"{base}_{node_id}"
        k = 1
        while name in seen:
            k += 1
            name = f"{base}_{node_id}_{k}"
        seen.add(name)
        names.append(name + ".glb")
    return names
