"""The GLB container (glTF 2.0's binary file): its header and chunks read and written, once.

A GLB is a 12-byte header (``glTF``, version 2, total length), a JSON chunk and an optional
binary chunk, each an 8-byte header (length, kind) and its data padded to 4 bytes (the JSON with
spaces, the binary with zeros). :func:`split_glb` reads one (the plain-glTF reader, the rig
reader), :func:`read_glb_json` reads only the header and JSON of a file (the face count of a
big file), and :class:`GlbBuilder` writes one view and accessor at a time (the plain-glTF
writer, the textured export, the rig).
"""

from __future__ import annotations

import json
import struct
from typing import TYPE_CHECKING, BinaryIO

if TYPE_CHECKING:
    import numpy as np

MAGIC = b"glTF"
JSON_CHUNK, BIN_CHUNK = 0x4E4F534A, 0x004E4942  # "JSON", "BIN\0" as little-endian uint32
_COMPONENTS = {"float32": 5126, "uint32": 5125}
# No numpy or mesh type at import: the command-line client reads GLB headers too (mesh/header.py).


def split_glb(data: bytes, name: str) -> tuple[bytes, bytes | None]:
    """The JSON chunk and the binary chunk (None when absent) of GLB ``data``.

    Raises:
        MeshError: naming ``name``: truncated, a version other than 2 (1: glTF 1.0), or no JSON
            chunk first.
    """
    from .triangle_mesh import MeshError

    if len(data) < 20 or data[:4] != MAGIC:
        raise MeshError(f"{name!r} is truncated (a GLB header needs 20 bytes); export it again")
    _, version, length = struct.unpack_from("<4sII", data)
    if version == 1:
        raise MeshError(
            f"{name!r} is glTF 1.0, and only glTF 2.0 is read; convert it with gltf-pipeline "
            "(npx gltf-pipeline -i old.gltf -o new.glb) or re-export it from your 3D tool as glTF 2.0"
        )
    if version != 2:
        raise MeshError(f"{name!r} is a GLB of version {version}; only glTF 2.0 is read: export it again")
    if length > len(data):
        raise MeshError(
            f"{name!r} is truncated: its header says {length} bytes, the file has {len(data)}; "
            "export it again"
        )
    chunks, offset = [], 12
    while offset + 8 <= length:
        size, kind = struct.unpack_from("<II", data, offset)
        if offset + 8 + size > length:
            raise MeshError(f"{name!r} is truncated inside a chunk; export it again")
        chunks.append((kind, data[offset + 8 : offset + 8 + size]))
        offset += 8 + size  # chunkLength counts the chunk's padding
    if not chunks or chunks[0][0] != JSON_CHUNK:
        raise MeshError(f"{name!r} is a GLB without a JSON chunk first; export it again")
    return chunks[0][1], next((c for k, c in chunks[1:] if k == BIN_CHUNK), None)


def read_glb_json(f: BinaryIO) -> dict | None:
    """The JSON of the GLB open in ``f`` (at its start), reading only the header and that chunk;
    None when ``f`` holds no GLB. Raises ValueError for JSON that does not parse."""
    head = f.read(20)
    if len(head) < 20 or head[:4] != MAGIC:
        return None
    length, kind = struct.unpack_from("<II", head, 12)
    if kind != JSON_CHUNK:
        return None
    return json.loads(f.read(length).decode("utf-8"))


class GlbBuilder:
    """A GLB made one buffer view and accessor at a time; :meth:`glb` adds the document."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []
        self.size = 0
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def view(self, data: bytes, target: int | None = None) -> int:
        """Append ``data`` as a buffer view (``target``: 34962 vertices, 34963 indices); its index."""
        entry = {"buffer": 0, "byteOffset": self.size, "byteLength": len(data)}
        if target is not None:
            entry["target"] = target
        pad = -len(data) % 4
        self.chunks.append(data + b"\0" * pad)
        self.size += len(data) + pad
        self.views.append(entry)
        return len(self.views) - 1

    def accessor(
        self, array: np.ndarray, kind: str, target: int | None = None, bounds: bool | None = None
    ) -> int:
        """Append (N, ...) float32 or uint32 ``array`` as an accessor of ``kind`` (``"VEC3"``...);
        its index. ``bounds``: write min / max (None: for float VEC3, as POSITION needs)."""
        entry = {
            "bufferView": self.view(array.tobytes(), target),  # C order, whatever the layout
            "componentType": _COMPONENTS[array.dtype.name],
            "count": int(array.shape[0]),
            "type": kind,
        }
        if bounds is None:
            bounds = kind == "VEC3" and array.dtype.name == "float32"
        if bounds and len(array):
            entry["min"], entry["max"] = array.min(axis=0).tolist(), array.max(axis=0).tolist()
        self.accessors.append(entry)
        return len(self.accessors) - 1

    def glb(self, doc: dict) -> bytes:
        """The GLB of ``doc`` (its accessors, buffer views and buffer set here) and the views."""
        doc["accessors"], doc["bufferViews"] = self.accessors, self.views
        binary = b"".join(self.chunks)
        doc["buffers"] = [{"byteLength": len(binary)}]
        text = json.dumps(doc, separators=(",", ":")).encode("utf-8")
        text += b" " * (-len(text) % 4)
        total = 12 + 8 + len(text) + 8 + len(binary)
        return b"".join(
            [
                struct.pack("<4sII", MAGIC, 2, total),
                struct.pack("<II", len(text), JSON_CHUNK),
                text,
                struct.pack("<II", len(binary), BIN_CHUNK),
                binary,
            ]
        )
