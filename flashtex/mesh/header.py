"""Triangle counts of mesh files read from their headers, without loading them.

Used to refuse a file that is over a face limit, or would not fit in memory, before parsing it
(parsing a 50-million-face file takes minutes and tens of GiB). Counts are of triangles as the
file stores them: binary STL and glTF give them exactly; PLY and OBJ count faces as written, so
a polygon counts once however many triangles it becomes.
"""

from __future__ import annotations

import json
import os
import re
import struct

from .glb import read_glb_json

# The mesh files the pack loads (here, so the torch-free client can name them too).
MESH_EXTENSIONS = (".glb", ".gltf", ".obj", ".ply", ".stl")
# What a mesh upload may be: a mesh file, or an asset zip holding one (flashtex.mesh.asset_zip).
UPLOAD_EXTENSIONS = (*MESH_EXTENSIONS, ".zip")
_CHUNK = 1 << 24
_PLY_FACES = re.compile(rb"^element\s+face\s+(\d+)\s*$", re.MULTILINE)


def count_faces(path: str | os.PathLike) -> int | None:
    """The number of faces ``path`` declares, or None when its format does not say cheaply.

    Args:
        path: a ``.stl``, ``.ply``, ``.glb``, ``.gltf`` or ``.obj`` file.

    Returns:
        Binary STL: its triangle count. ASCII STL: its ``facet`` lines. PLY: ``element face``
        of its header. glTF/GLB: the triangles of its triangle, strip and fan primitives, once
        per mesh (instancing by nodes is not counted). OBJ: its ``f`` lines. None for anything
        unreadable: the loader reports that.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    try:
        with open(path, "rb") as f:
            if ext == ".stl":
                return _stl(f, os.path.getsize(path))
            if ext == ".ply":
                match = _PLY_FACES.search(f.read(1 << 16).split(b"end_header")[0])
                return int(match.group(1)) if match else None
            if ext == ".glb":
                doc = read_glb_json(f)
                return None if doc is None else _gltf(doc)
            if ext == ".gltf":
                return _gltf(json.load(f))
            if ext == ".obj":
                return _count_lines(f, b"f ")
    except (OSError, ValueError, KeyError, TypeError, IndexError, AttributeError, struct.error):
        return None
    return None


def _stl(f, size: int) -> int | None:
    head = f.read(84)
    if len(head) == 84:
        declared = struct.unpack("<I", head[80:84])[0]
        if 84 + 50 * declared == size:
            return declared
    f.seek(0)
    return _count_lines(f, b"facet ") if head.lstrip().startswith(b"solid") else None


def _gltf(doc: dict) -> int:
    accessors = doc.get("accessors", [])
    total = 0
    for mesh in doc.get("meshes", []):
        for prim in mesh.get("primitives", []):
            mode = prim.get("mode", 4)
            if mode not in (4, 5, 6):
                continue
            source = prim["indices"] if "indices" in prim else prim["attributes"]["POSITION"]
            count = int(accessors[source]["count"])
            total += (
                count // 3 if mode == 4 else max(count - 2, 0)
            )  # strips and fans: one per index after two
    return total


def _count_lines(f, start: bytes) -> int:
    """Lines beginning with ``start`` (after optional blanks), read in 16 MiB chunks."""
    pattern = re.compile(rb"\n[ \t]*" + re.escape(start))
    total, tail = 0, b"\n"
    while chunk := f.read(_CHUNK):
        block = tail + chunk
        cut = block.rfind(b"\n")  # the line begun there may go on in the next chunk
        total += len(pattern.findall(block, 0, cut))
        tail = block[cut:]
    return total + len(pattern.findall(tail))
