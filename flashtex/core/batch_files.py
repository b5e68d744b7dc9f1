"""The server files a batch run may remove when it cleans up after itself, and only those.

A run uploads meshes (and a glTF's buffers), reference sheets, rigs and environment maps to
``input/3d``, or unpacks an asset zip into a folder there (named ``input:3d/<folder>/``, and only
removable when it holds :data:`ZIP_MARKER`, which the unpacking writes), and ExportGLB leaves its
GLBs in ``output/flashtex/batch``. Cleaning up names each
file as ``input:<path>`` or ``output:<path>`` relative to ComfyUI's input or output folder;
anything outside those two subfolders, or of another kind, is refused, so a cleanup request can
never reach the user's own files.
"""

from __future__ import annotations

import os
import shutil

from .paths import PathError, resolve_inside

ZIP_MARKER = ".flashtex-zip"  # in every folder the pack unpacked an asset zip into

BATCH_FOLDERS = {"input": "3d", "output": os.path.join("flashtex", "batch")}
BATCH_SUFFIXES = {
    "input": (
        ".glb",
        ".gltf",
        ".bin",
        ".obj",
        ".mtl",
        ".ply",
        ".stl",
        ".png",
        ".jpg",
        ".jpeg",
        ".webp",
        ".hdr",
        ".exr",
        ".json",
    ),  # fmt: skip
    "output": (".glb",),
}


def removable(entry: str, roots: dict[str, str]) -> str:
    """The absolute path of a batch file named ``kind:relative`` (kind ``input`` or ``output``).

    Args:
        entry: such as ``"input:3d/chair_ab12cd34.glb"`` or ``"output:flashtex/batch/x_00001_.glb"``.
        roots: ComfyUI's ``{"input": folder, "output": folder}``.

    Raises:
        PathError: another kind, a path outside ``input/3d`` or ``output/flashtex/batch``, or a
            file type a batch does not write.

    >>> removable("output:../../etc/passwd", {"input": "/c/input", "output": "/c/output"})
    Traceback (most recent call last):
    ...
    flashtex.core.paths.PathError: 'output:../../etc/passwd' is not a file a batch leaves ...
    """
    kind, _, relative = entry.partition(":")
    if kind not in BATCH_FOLDERS or kind not in roots:
        raise PathError(f"{entry!r}: name a batch file as input:<path> or output:<path>")
    folder = resolve_inside(roots[kind], BATCH_FOLDERS[kind])
    try:
        full = resolve_inside(roots[kind], relative)
    except PathError:
        full = ""
    inside = bool(full) and os.path.commonpath([folder, full]) == folder and full != folder
    if not inside or not full.lower().endswith(BATCH_SUFFIXES[kind]):
        where = f"{kind}/{BATCH_FOLDERS[kind].replace(os.sep, '/')}"
        raise PathError(f"{entry!r} is not a file a batch leaves ({where})")
    return full


def remove_batch_file(entry: str, roots: dict[str, str]) -> bool:
    """Remove what ``entry`` names (a file, or a folder an asset zip was unpacked into): True
    when removed, False when it was not there.

    Raises:
        PathError: what :func:`removable` refuses, or a folder the pack did not unpack.
    """
    if entry.startswith("input:") and entry.endswith("/"):
        kind, _, relative = entry.rstrip("/").partition(":")
        folder = resolve_inside(roots[kind], BATCH_FOLDERS[kind])
        full = resolve_inside(roots[kind], relative)
        if os.path.dirname(full) != folder:
            raise PathError(f"{entry!r} is not a folder a batch leaves (input/3d/<folder>/)")
        if not os.path.isdir(full):
            return False
        if not os.path.isfile(os.path.join(full, ZIP_MARKER)) or os.path.islink(full):
            raise PathError(f"{entry!r} was not unpacked by FlashTex from a zip: it is left alone")
        shutil.rmtree(full)
        return True
    path = removable(entry, roots)
    try:
        os.remove(path)
    except FileNotFoundError:
        return False
    return True
