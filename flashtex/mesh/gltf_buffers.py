"""The binary data a glTF file points to: buffers (the GLB's chunk, files beside it, data URIs;
only from inside the file's own folder), buffer views (meshopt-compressed ones decoded) and
accessors, read as the glTF 2.0 specification says (little-endian, ``byteStride``, sparse
substitution, ``normalized`` integers mapped to [0, 1] or [-1, 1])."""

from __future__ import annotations

import base64
import os
import urllib.parse
from typing import Any

import numpy as np

from .gltf_doc import GltfDoc, json_type
from .triangle_mesh import MeshError

_COMPONENT = {
    5120: np.int8,
    5121: np.uint8,
    5122: np.int16,
    5123: np.uint16,
    5125: np.uint32,
    5126: np.float32,
}


_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


_MAX_COUNT = 1 << 28  # elements per accessor: far above any mesh LoadMesh's face limit lets through


_MESHOPT_FIX = (
    "install the meshopt package (pip install meshopt), or re-export it without meshopt compression "
    "(gltfpack without -c, gltf-transform without meshopt)"
)


def inside(folder: str, uri: str) -> str | None:
    """The path of a relative URI inside ``folder`` (or below), None when it would leave it."""
    rel = urllib.parse.unquote(uri)
    if os.path.isabs(rel) or "://" in uri or rel.startswith(("/", "\\")):
        return None
    full = os.path.realpath(os.path.join(folder, rel))
    root = os.path.realpath(folder)
    return full if os.path.commonpath([full, root]) == root else None


def data_uri(uri: str) -> bytes | None:
    if not uri.startswith("data:"):
        return None
    head, _, body = uri.partition(",")
    if head.endswith(";base64"):
        return base64.b64decode(body, validate=False)
    return urllib.parse.unquote_to_bytes(body)


class Buffers:
    """Each buffer's bytes, read on first use (a meshopt fallback buffer has none)."""

    def __init__(self, doc: GltfDoc, folder: str, binary: bytes | None):
        self.doc, self.folder, self.binary = doc, folder, binary
        self.cache: dict[int, bytes] = {}

    def __getitem__(self, i: int) -> bytes:
        if i in self.cache:
            return self.cache[i]
        doc, path = self.doc, f"buffers[{i}]"
        buf = doc.items("buffers")[i]
        length = doc.get(buf, "byteLength", int, path)
        uri = doc.get(buf, "uri", str, path, default=None)
        if uri is None:
            data = self.binary if i == 0 else None
            if data is None:
                raise doc.error(
                    path,
                    "the buffer has no uri and the file has no binary chunk for it",
                    "export it again as one .glb",
                )
        elif (data := data_uri(uri)) is None:
            file = inside(self.folder, uri)
            if file is None:
                raise doc.error(
                    f"{path}.uri",
                    f"the buffer file {uri!r} lies outside the file's folder",
                    "put the .bin next to the .gltf",
                )
            if not os.path.isfile(file):
                raise MeshError(
                    f"{doc.name!r} needs its buffer file {urllib.parse.unquote(uri)!r} ({path}.uri), which "
                    "is not in its folder: upload the .bin files beside the .gltf, or export a single .glb"
                )
            with open(file, "rb") as f:
                data = f.read()
        if len(data) < length:
            raise doc.error(
                path,
                f"the buffer has {len(data)} bytes, fewer than its byteLength {length}",
                "the file is truncated: export it again",
            )
        self.cache[i] = data
        return data


class Views:
    """Each bufferView's bytes; ``EXT_meshopt_compression`` views decoded."""

    def __init__(self, doc: GltfDoc, buffers: Buffers):
        self.doc, self.buffers = doc, buffers
        self.cache: dict[int, bytes] = {}

    def stride(self, i: int) -> int | None:
        """A view's ``byteStride`` (4..252, a multiple of 4, as the specification bounds it), or None."""
        view = self.doc.items("bufferViews")[i]
        stride = self.doc.get(view, "byteStride", int, f"bufferViews[{i}]", default=None)
        if stride is not None and not (4 <= stride <= 252 and stride % 4 == 0):
            raise self.doc.error(
                f"bufferViews[{i}].byteStride", f"{stride} is not 4..252 in steps of 4", "re-export it"
            )
        return stride

    def __getitem__(self, i: int) -> bytes:
        if i not in self.cache:
            self.cache[i] = self._read(i)
        return self.cache[i]

    def _slice(self, obj: dict, path: str) -> bytes:
        doc = self.doc
        b = doc.index(obj, "buffer", "buffers", path)
        start = doc.get(obj, "byteOffset", int, path, default=0)
        length = doc.get(obj, "byteLength", int, path)
        data = self.buffers[b]
        if start < 0 or length < 0 or start + length > len(data):
            raise doc.error(
                path,
                f"bytes {start}..{start + length} lie outside buffer {b} ({len(data)} bytes)",
                "the file is truncated: export it again",
            )
        return data[start : start + length]

    def _read(self, i: int) -> bytes:
        doc, path = self.doc, f"bufferViews[{i}]"
        view = doc.items("bufferViews")[i]
        ext = (
            view.get("extensions", {}).get("EXT_meshopt_compression")
            if isinstance(view.get("extensions"), dict)
            else None
        )
        if ext is None:
            return self._slice(view, path)
        try:
            import meshopt
        except ImportError as exc:
            raise MeshError(
                f"{doc.name!r} is compressed with EXT_meshopt_compression; {_MESHOPT_FIX}"
            ) from exc
        epath = f"{path}.extensions.EXT_meshopt_compression"
        source = self._slice(ext, epath)
        count = doc.get(ext, "count", int, epath)
        stride = doc.get(ext, "byteStride", int, epath)
        mode = doc.get(ext, "mode", str, epath)
        flt = doc.get(ext, "filter", str, epath, default="NONE")
        try:
            rows = meshopt.decode_gltf_buffer(source, count, stride, mode, flt)
        except Exception as exc:  # the decoder's own error types
            raise doc.error(
                epath, f"the meshopt data does not decode ({exc})", "the file is damaged: export it again"
            ) from exc
        data = np.asarray(rows)
        if mode != "ATTRIBUTES":
            data = data.astype({2: np.uint16, 4: np.uint32}[stride])
        return data.tobytes()


class Accessors:
    """Accessors as numpy arrays, (count, width), normalized integers as float32."""

    def __init__(self, doc: GltfDoc, views: Views):
        self.doc, self.views = doc, views

    def count(self, i: int) -> int:
        return self.doc.get(self.doc.items("accessors")[i], "count", int, f"accessors[{i}]")

    def spec(self, i: int) -> tuple[np.dtype, int, int, bool]:
        doc, path = self.doc, f"accessors[{i}]"
        acc = doc.items("accessors")[i]
        component = doc.get(acc, "componentType", int, path)
        if component not in _COMPONENT:
            raise doc.error(
                f"{path}.componentType", f"{component} is not a glTF component type", "re-export it"
            )
        kind = doc.get(acc, "type", str, path)
        if kind not in _WIDTH:
            raise doc.error(f"{path}.type", f"{kind!r} is not a glTF accessor type", "re-export it")
        count = doc.get(acc, "count", int, path)
        if not 0 <= count <= _MAX_COUNT:
            raise doc.error(f"{path}.count", f"a count of {count} (0..{_MAX_COUNT} are read)", "re-export it")
        normalized = doc.get(acc, "normalized", bool, path, default=False)
        return np.dtype(_COMPONENT[component]).newbyteorder("<"), _WIDTH[kind], count, normalized

    def raw(self, i: int) -> np.ndarray:
        """(count, width) in the accessor's own component type (no normalization)."""
        doc, path = self.doc, f"accessors[{i}]"
        acc = doc.items("accessors")[i]
        dtype, width, count, _ = self.spec(i)
        out = np.zeros((count, width), dtype)
        if "bufferView" in acc:
            v = doc.index(acc, "bufferView", "bufferViews", path)
            out = self._strided(
                self.views[v],
                self.views.stride(v),
                doc.get(acc, "byteOffset", int, path, default=0),
                dtype,
                width,
                count,
                path,
                v,
            )
        if "sparse" in acc:
            out = self._sparse(acc["sparse"], out.copy(), dtype, width, path)
        return out

    def _strided(
        self,
        data: bytes,
        stride: int | None,
        offset: int,
        dtype: np.dtype,
        width: int,
        count: int,
        path: str,
        v: int,
    ) -> np.ndarray:
        item = dtype.itemsize * width
        stride = stride or item
        if stride < item:
            raise self.doc.error(
                path, f"elements of {item} bytes overlap in bufferView {v}'s stride {stride}", "re-export it"
            )
        if count == 0:
            return np.zeros((0, width), dtype)
        end = offset + stride * (count - 1) + item
        if offset < 0 or end > len(data):
            raise self.doc.error(
                path,
                f"{count} elements need bytes {offset}..{end} of bufferView {v}, which has {len(data)}",
                "the file is truncated or damaged: export it again",
            )
        rows = np.lib.stride_tricks.as_strided(
            np.frombuffer(data, np.uint8, end - offset, offset), (count, item), (stride, 1)
        )
        return np.ascontiguousarray(rows).view(dtype).reshape(count, width)

    def _sparse(self, sparse: Any, out: np.ndarray, dtype: np.dtype, width: int, path: str) -> np.ndarray:
        doc, spath = self.doc, f"{path}.sparse"
        if not isinstance(sparse, dict):
            raise doc.error(spath, f"expected an object, found {json_type(sparse)}", "re-export it")
        n = doc.get(sparse, "count", int, spath)
        parts = []
        for key, kind, w in (("indices", None, 1), ("values", dtype, width)):
            part = doc.get(sparse, key, dict, spath)
            ppath = f"{spath}.{key}"
            v = doc.index(part, "bufferView", "bufferViews", ppath)
            if kind is None:
                component = doc.get(part, "componentType", int, ppath)
                if component not in (5121, 5123, 5125):
                    raise doc.error(
                        f"{ppath}.componentType", f"{component} is not an unsigned index type", "re-export it"
                    )
                kind = np.dtype(_COMPONENT[component]).newbyteorder("<")
            parts.append(
                self._strided(
                    self.views[v],
                    None,
                    doc.get(part, "byteOffset", int, ppath, default=0),
                    kind,
                    w,
                    n,
                    ppath,
                    v,
                )
            )
        where = parts[0].reshape(-1).astype(np.int64)
        if len(where) and (where.min() < 0 or where.max() >= len(out)):
            raise doc.error(
                f"{spath}.indices",
                f"index {int(where.max())} is out of range for {len(out)} elements",
                "re-export it",
            )
        out[where] = parts[1]
        return out

    def floats(self, i: int) -> np.ndarray:
        """(count, width) float32, ``normalized`` integers mapped as the specification says."""
        dtype, _, _, normalized = self.spec(i)
        return to_float(self.raw(i), normalized)


def to_float(a: np.ndarray, normalized: bool) -> np.ndarray:
    if a.dtype.kind == "f" or not normalized:
        return a.astype(np.float32)
    info = np.iinfo(a.dtype)
    if info.min == 0:
        return (a.astype(np.float64) / info.max).astype(np.float32)
    return np.maximum(a.astype(np.float64) / info.max, -1.0).astype(np.float32)
