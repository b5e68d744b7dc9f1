"""File names from users, kept inside the folder they are meant for."""

from __future__ import annotations

import hashlib
import os


class PathError(ValueError):
    """A user-given path that leaves its folder."""


def resolve_inside(root: str | os.PathLike, relative: str) -> str:
    """Join ``relative`` to ``root`` and refuse the result if it is not inside ``root``.

    Symlinks are resolved first, so a link out of the folder is refused too.

    Raises:
        PathError: absolute paths, ``..`` escapes, or links that point outside ``root``.

    Example:
        >>> import tempfile
        >>> root = tempfile.mkdtemp()
        >>> resolve_inside(root, "3d/vase.glb") == os.path.join(os.path.realpath(root), "3d", "vase.glb")
        True
        >>> resolve_inside(root, "../secret.glb")
        Traceback (most recent call last):
        ...
        flashtex.core.paths.PathError: '../secret.glb' points outside the folder
    """
    root_real = os.path.realpath(root)
    if os.path.isabs(relative):
        raise PathError(f"{relative!r} is an absolute path; give a path relative to the folder")
    full = os.path.realpath(os.path.join(root_real, relative))
    if os.path.commonpath([root_real, full]) != root_real:
        raise PathError(f"{relative!r} points outside the folder")
    return full


def list_files(root: str | os.PathLike, extensions: tuple[str, ...]) -> list[str]:
    """Sorted paths (relative to ``root``, '/'-separated) of files with one of ``extensions``."""
    root = os.fspath(root)
    found = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for name in filenames:
            if name.lower().endswith(extensions):
                rel = os.path.relpath(os.path.join(dirpath, name), root)
                found.append(rel.replace(os.sep, "/"))
    return sorted(found)


def write_file_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file beside it, renamed into place: a
    reader never sees half a file, and a failed write leaves the old one (and no part file)."""
    path = os.fspath(path)
    part = f"{path}.part{os.getpid()}"
    try:
        with open(part, "wb") as f:
            f.write(data)
        os.replace(part, path)
    finally:
        if os.path.exists(part):
            os.remove(part)


FULL_DIGEST_BYTES = 64 << 20


def file_digest(path: str | os.PathLike, chunk: int = 1 << 20, whole: bool = False) -> str:
    """A cache key that changes when the file is edited: SHA-256 of its content.

    Files over :data:`FULL_DIGEST_BYTES` hash their size, modification time and first and last
    ``FULL_DIGEST_BYTES / 2`` instead: hashing all of a multi-GiB scan would take seconds on
    every queued prompt, and an edit changes the modification time anyway. ``whole`` hashes
    all of every file: a digest that names the content wherever the file is copied (job ids).
    """
    h = hashlib.sha256()
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        if size > FULL_DIGEST_BYTES and not whole:
            h.update(f"{size}:{os.stat(path).st_mtime_ns}".encode())
            half = FULL_DIGEST_BYTES // 2
            for offset in (0, size - half):
                f.seek(offset)
                _update(h, f, half, chunk)
        else:
            _update(h, f, size, chunk)
    return h.hexdigest()


def _update(h, f, count: int, chunk: int) -> None:
    while count > 0 and (block := f.read(min(chunk, count))):
        h.update(block)
        count -= len(block)
