"""A downloaded asset zip (a glTF with its ``.bin`` and textures, an OBJ with its ``.mtl``) unpacked
safely into one folder, and the mesh inside it found.

Artists download assets as zips. :func:`unpack_asset_zip` checks the whole central directory
before it writes a byte: every name must stay inside the folder (no absolute path, drive letter,
``..`` or NUL), no entry may be a link or encrypted, two names may not collide, and the file
count and the declared unpacked size must be within :class:`ZipLimits`, and so must the ratio of
unpacked to packed size (a zip bomb). It then unpacks into a hidden temporary folder beside the
destination, counting the bytes really produced (a header may lie about sizes), and renames the
folder into place only when everything came out: a refusal leaves nothing behind.

The folder is named after the zip's stem and the first 8 hex digits of its SHA-256, so the same
download unpacks once and two different ``chair.zip`` files never share a folder. A marker file
(:data:`MARKER`) says the pack made it, so a batch cleanup may remove it whole. macOS resource
forks (``__MACOSX/``, ``._*``) and ``.DS_Store`` files are skipped.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import stat
import uuid
import zipfile
from dataclasses import dataclass

from ..core.batch_files import ZIP_MARKER as MARKER
from .header import MESH_EXTENSIONS
from .triangle_mesh import MeshError

# The mesh a zip holds, when it holds several: the format that carries most (materials, UVs) first.
MESH_PREFERENCE = (".glb", ".gltf", ".obj", ".ply", ".stl")
_DRIVE = re.compile(r"^[A-Za-z]:")
_SAFE_STEM = re.compile(r"[^A-Za-z0-9._-]+")


@dataclass(frozen=True)
class ZipLimits:
    """What an asset zip may hold: files, unpacked bytes in all, and unpacked / packed per file."""

    max_files: int = 2000
    max_bytes: int = 2 << 30
    max_ratio: float = 200.0


@dataclass(frozen=True)
class UnpackedZip:
    """Where a zip went: ``folder`` and ``mesh`` relative to the destination root (``/``
    separated), every mesh file found (the chosen one first), and the number of files."""

    folder: str
    mesh: str
    meshes: tuple[str, ...]
    files: int


def _refuse(name: str, why: str, fix: str = "unpack it yourself and upload its files") -> MeshError:
    return MeshError(f"{name!r} cannot be unpacked: {why}; {fix}")


def _member_path(name: str, info: zipfile.ZipInfo) -> tuple[str, ...] | None:
    """The parts of a member's path, None for macOS clutter; raises on a path that would escape."""
    raw = info.filename
    if "\0" in raw:
        raise _refuse(name, f"an entry's name holds a NUL character ({raw!r})")
    parts = tuple(p for p in raw.replace("\\", "/").split("/") if p not in ("", "."))
    if raw.startswith(("/", "\\")) or _DRIVE.match(raw) or ".." in parts:
        raise _refuse(name, f"the entry {raw!r} points outside the zip's folder", "it is not a safe zip")
    if not parts or parts[0] == "__MACOSX" or parts[-1] == ".DS_Store" or parts[-1].startswith("._"):
        return None
    return parts


def _check(name: str, archive: zipfile.ZipFile, limits: ZipLimits) -> dict[tuple[str, ...], zipfile.ZipInfo]:
    """The files to unpack by path, every entry checked (see the module's description)."""
    files: dict[tuple[str, ...], zipfile.ZipInfo] = {}
    seen: set[str] = set()
    total = 0
    for info in archive.infolist():
        parts = _member_path(name, info)
        mode = info.external_attr >> 16
        if stat.S_ISLNK(mode):
            raise _refuse(name, f"the entry {info.filename!r} is a link", "it is not a safe zip")
        if info.flag_bits & 0x1:
            raise _refuse(name, f"the entry {info.filename!r} is encrypted", "unzip it with its password")
        if parts is None or info.is_dir():
            continue
        key = "/".join(parts).lower()
        if key in seen:
            raise _refuse(name, f"two entries are named {'/'.join(parts)!r} (ignoring case)")
        seen.add(key)
        files[parts] = info
        total += info.file_size
        if len(files) > limits.max_files:
            raise _refuse(name, f"it holds more than {limits.max_files} files")
        if total > limits.max_bytes:
            raise _refuse(name, f"it unpacks to more than {limits.max_bytes >> 20} MiB")
        if info.file_size > limits.max_ratio * max(info.compress_size, 1024):
            raise _refuse(
                name,
                f"the entry {info.filename!r} unpacks {info.file_size} bytes from {info.compress_size} "
                f"(more than {limits.max_ratio:.0f} to 1: a zip bomb)",
                "it is not a safe zip",
            )
    # A file and a folder of one name cannot both be written.
    folders = {"/".join(p[:i]).lower() for p in files for i in range(1, len(p))}
    if clash := folders & seen:
        raise _refuse(name, f"{sorted(clash)[0]!r} is both a file and a folder")
    return files


def _meshes(paths: list[tuple[str, ...]]) -> list[str]:
    """The mesh files among ``paths``, the one to select first: the shallowest, then by
    :data:`MESH_PREFERENCE`, then by name."""
    found = [p for p in paths if os.path.splitext(p[-1])[1].lower() in MESH_EXTENSIONS]
    found.sort(key=lambda p: (len(p), MESH_PREFERENCE.index(os.path.splitext(p[-1])[1].lower()), p))
    return ["/".join(p) for p in found]


def _copy(archive: zipfile.ZipFile, info: zipfile.ZipInfo, dest: str, name: str) -> None:
    """Unpack one member, refusing when it produces more than it declared (the declared sizes
    were held to the limits, so the whole zip then is too)."""
    with archive.open(info) as src, open(dest, "xb") as out:
        written = 0
        while chunk := src.read(1 << 20):
            written += len(chunk)
            if written > info.file_size:
                raise _refuse(
                    name,
                    f"the entry {info.filename!r} unpacks to more than it declares",
                    "it is not a safe zip",
                )
            out.write(chunk)


def unpack_asset_zip(
    path: str | os.PathLike,
    root: str | os.PathLike,
    display_name: str | None = None,
    limits: ZipLimits = ZipLimits(),
) -> UnpackedZip:
    """Unpack the asset zip at ``path`` into a new folder under ``root`` and find its mesh.

    Args:
        path: the zip file.
        root: the folder the zip's own folder is made in (ComfyUI's ``input/3d``); it must exist.
        display_name: the name messages and the folder use (default: the file's own name).
        limits: what the zip may hold.

    Returns:
        :class:`UnpackedZip`. The same zip (same bytes) again returns the folder made the first
        time, unpacking nothing.

    Raises:
        MeshError: not a zip, a damaged one, an unsafe entry (a path outside the folder, a link,
            a bomb, over the limits), no mesh inside; nothing is left under ``root`` then.
    """
    name = display_name or os.path.basename(os.fspath(path))
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    stem = _SAFE_STEM.sub("_", os.path.splitext(name)[0]).strip("._-")[:60] or "asset"
    folder = f"{stem}_{digest.hexdigest()[:8]}"
    final = os.path.join(os.fspath(root), folder)
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise _refuse(
            name, f"it is not a zip file ({exc})", "upload the zip as downloaded, or its files"
        ) from exc
    with archive:
        files = _check(name, archive, limits)
        meshes = _meshes(list(files))
        if not meshes:
            raise _refuse(
                name,
                f"it holds no mesh ({', '.join(MESH_EXTENSIONS)}) among its {len(files)} files",
                "zip the mesh with the files it needs",
            )
        result = UnpackedZip(
            folder, f"{folder}/{meshes[0]}", tuple(f"{folder}/{m}" for m in meshes), len(files)
        )
        if os.path.isfile(os.path.join(final, MARKER)):
            return result
        temp = os.path.join(os.fspath(root), f".flashtex-unzip-{uuid.uuid4().hex[:12]}")
        os.makedirs(temp)
        try:
            for parts, info in files.items():
                dest = os.path.join(temp, *parts)
                os.makedirs(os.path.dirname(dest), exist_ok=True)
                try:
                    _copy(archive, info, dest, name)
                except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, NotImplementedError) as exc:
                    raise _refuse(name, f"the entry {info.filename!r} does not unpack ({exc})") from exc
                except OSError as exc:  # a name too long for the disk, a full disk
                    raise _refuse(
                        name, f"the entry {info.filename!r} cannot be written ({exc.strerror})"
                    ) from exc
            with open(os.path.join(temp, MARKER), "w", encoding="utf-8") as f:
                f.write(f"unpacked by FlashTex from {name}\n")
            try:
                os.rename(temp, final)
            except OSError as exc:  # made meanwhile by another upload of the same zip?
                if os.path.isfile(os.path.join(final, MARKER)):
                    shutil.rmtree(temp)
                    return result
                raise _refuse(
                    name, f"a folder {folder!r} that the pack did not make is in the way", "move it away"
                ) from exc
        except BaseException:
            shutil.rmtree(temp, ignore_errors=True)
            raise
    return result
