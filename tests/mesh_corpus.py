"""A corpus of mesh files as other tools write them, each with the surface it must give or the error.

Every file is built here from numbers, so its true surface area is known exactly: Draco,
meshopt and quantized glTF, triangle strips and fans, concave OBJ and PLY polygons, a face that
repeats its loop, mirrored, non-uniformly scaled and instanced nodes, 32-bit indices, two UV sets;
and broken ones (glTF 1.0, an index out of range, a missing buffer, a wrong JSON type, points
only, an unknown required extension, damaged Draco data).

``python tests/mesh_corpus.py DIR`` writes the corpus to DIR (the Blender comparison,
``bench/blender_mesh_corpus.py``, reads it from there).
"""

from __future__ import annotations

import json
import struct
import sys
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FLOAT, UINT, USHORT, SHORT, BYTE, UBYTE = 5126, 5125, 5123, 5122, 5120, 5121
_NUMPY = {
    FLOAT: np.float32,
    UINT: np.uint32,
    USHORT: np.uint16,
    SHORT: np.int16,
    BYTE: np.int8,
    UBYTE: np.uint8,
}
_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}


@dataclass(frozen=True)
class CorpusFile:
    """One corpus entry: ``write(dir)`` makes the file(s) and returns the one to load.

    ``area`` is the true surface area in the file's units (None for a file that must be
    refused); ``error`` a regex the refusal's message must match; ``needs`` an optional module
    the file needs to be read (the test skips without it); ``colour`` the :data:`QUADRANTS` key
    every face of a textured file shows.
    """

    name: str
    write: Callable[[Path], Path]
    area: float | None = None
    error: str | None = None
    needs: str | None = None
    colour: str | None = None


def triangle_area(v: np.ndarray, f: np.ndarray) -> float:
    t = np.asarray(v, np.float64)[np.asarray(f)]
    return float(0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum())


# ---------------------------------------------------------------- shapes


def box(size=(2.0, 1.0, 0.5)) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A closed box centred at the origin: 24 vertices (flat normals, one UV quad a side), 12 triangles.

    Returns ``(v_pos, v_nrm, v_uv, faces)``, counter-clockwise seen from outside, UVs in [0, 1].
    """
    sx, sy, sz = (s / 2 for s in size)
    sides = [  # (normal, two in-plane axes whose cross is the normal)
        ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
        ((-1, 0, 0), (0, 0, 1), (0, 1, 0)),
        ((0, 1, 0), (0, 0, 1), (1, 0, 0)),
        ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
        ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
        ((0, 0, -1), (0, 1, 0), (1, 0, 0)),
    ]
    half = np.array([sx, sy, sz])
    pos, nrm, uv, faces = [], [], [], []
    for k, (n, a, b) in enumerate(sides):
        n, a, b = (np.array(x, float) for x in (n, a, b))
        base = len(pos)
        for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            pos.append((n + du * a + dv * b) * half)
            nrm.append(n)
            uv.append(((k % 3 + 0.05 + 0.45 * (du + 1)) / 3, (k // 3 + 0.05 + 0.45 * (dv + 1)) / 2))
        faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return (np.array(pos, np.float32), np.array(nrm, np.float32), np.array(uv, np.float32), np.array(faces))


BOX_AREA = 2 * (2 * 1 + 2 * 0.5 + 1 * 0.5)


def star(points: int = 33, outer: float = 1.0, inner: float = 0.35) -> np.ndarray:
    """(2 * points, 2) corners of a concave star, counter-clockwise."""
    t = np.linspace(0, 2 * np.pi, 2 * points, endpoint=False)
    r = np.where(np.arange(2 * points) % 2 == 0, outer, inner)
    return np.stack([r * np.cos(t), r * np.sin(t)], axis=1)


def polygon_area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def star_prism(height: float = 0.5) -> tuple[np.ndarray, list[list[int]], float]:
    """A prism on a 66-cornered star: two n-gon caps and quad sides. ``(v_pos, polygons, area)``."""
    xy = star()
    n = len(xy)
    v = np.concatenate([np.c_[xy, np.zeros(n)], np.c_[xy, np.full(n, height)]])
    bottom = list(range(n - 1, -1, -1))
    top = list(range(n, 2 * n))
    sides = [[i, (i + 1) % n, n + (i + 1) % n, n + i] for i in range(n)]
    perimeter = float(np.linalg.norm(xy - np.roll(xy, -1, axis=0), axis=1).sum())
    return v, [bottom, top, *sides], 2 * polygon_area(xy) + perimeter * height


def star_washer(height: float = 0.5) -> tuple[np.ndarray, list[list[int]], float]:
    """The star prism with a ten-cornered star hole through it, each cap one bridge polygon.

    A cap's corner sequence goes from the outline's corner 0 along a bridge edge to the hole,
    round the hole the other way, back along the same edge, then round the outline: 78 corners,
    two vertices visited twice, as LightWave and CAD exporters write a face with a hole.
    ``(v_pos, polygons, area)``; the walls are quads.
    """
    outer = star()
    small = star(5, 0.3, 0.15)
    hole = np.concatenate([small[:1], small[:0:-1]])  # clockwise, from the corner on the bridge
    xy = np.concatenate([outer, hole])
    n, m, k = len(xy), len(outer), len(hole)
    v = np.concatenate([np.c_[xy, np.zeros(n)], np.c_[xy, np.full(n, height)]])
    cap = [0, *range(m, m + k), m, *range(m)]  # counter-clockwise seen from +z
    top = [n + i for i in cap]
    bottom = cap[::-1]
    walls = [[i, (i + 1) % m, n + (i + 1) % m, n + i] for i in range(m)]
    walls += [[m + j, m + (j + 1) % k, n + m + (j + 1) % k, n + m + j] for j in range(k)]

    def perimeter(p: np.ndarray) -> float:
        return float(np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1).sum())

    caps = 2 * (polygon_area(outer) - polygon_area(hole))
    return v, [bottom, top, *walls], caps + (perimeter(outer) + perimeter(hole)) * height


# ---------------------------------------------------------------- glTF writing


class Gltf:
    """A glTF 2.0 document built accessor by accessor, written as .glb or .gltf + .bin."""

    def __init__(self) -> None:
        self.doc: dict = {"asset": {"version": "2.0", "generator": "flashtex tests/mesh_corpus.py"}}
        self.blob = bytearray()

    def _list(self, key: str) -> list:
        return self.doc.setdefault(key, [])

    def view(self, data: bytes, stride: int | None = None) -> int:
        self.blob += b"\0" * (-len(self.blob) % 4)
        entry = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if stride:
            entry["byteStride"] = stride
        self.blob += data
        self._list("bufferViews").append(entry)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, array: np.ndarray, component: int = FLOAT, normalized: bool = False, **extra) -> int:
        a = np.asarray(array)
        width = 1 if a.ndim == 1 else a.shape[1]
        data = np.ascontiguousarray(a.astype(_NUMPY[component])).reshape(len(a), width)
        row = data.itemsize * width
        if width > 1 and row % 4:  # each vertex attribute element starts on a 4-byte boundary
            stride = row + (-row % 4)
            padded = np.zeros((len(a), stride), np.uint8)
            padded[:, :row] = data.view(np.uint8).reshape(len(a), row)
            view = self.view(padded.tobytes(), stride)
        else:
            view = self.view(data.tobytes())
        entry = {
            "bufferView": view,
            "componentType": component,
            "count": len(a),
            "type": _TYPE[width],
            **extra,
        }
        if normalized:
            entry["normalized"] = True
        self._list("accessors").append(entry)
        return len(self.doc["accessors"]) - 1

    def position(self, v: np.ndarray, component: int = FLOAT, normalized: bool = False) -> int:
        a = np.asarray(v)
        return self.accessor(a, component, normalized, min=a.min(0).tolist(), max=a.max(0).tolist())

    def mesh(self, primitives: list[dict], name: str = "mesh") -> int:
        self._list("meshes").append({"name": name, "primitives": primitives})
        return len(self.doc["meshes"]) - 1

    def node(self, **node) -> int:
        self._list("nodes").append(node)
        return len(self.doc["nodes"]) - 1

    def scene(self, roots: list[int]) -> None:
        self.doc["scenes"], self.doc["scene"] = [{"nodes": roots}], 0

    def primitive(self, v, f, nrm=None, uv=None, mode: int | None = None, **more) -> dict:
        attributes = {"POSITION": self.position(v)}
        if nrm is not None:
            attributes["NORMAL"] = self.accessor(nrm)
        if uv is not None:
            attributes["TEXCOORD_0"] = self.accessor(uv)
        attributes.update(more)
        prim = {"attributes": attributes, "indices": self.accessor(np.asarray(f).reshape(-1), UINT)}
        if mode is not None:
            prim["mode"] = mode
        return prim

    def base_color(self, png: bytes, **info) -> int:
        """A material whose base colour is ``png`` (embedded), its textureInfo ``{"index", **info}``."""
        self._list("images").append({"bufferView": self.view(png), "mimeType": "image/png"})
        self._list("textures").append({"source": len(self.doc["images"]) - 1})
        slot = {"index": len(self.doc["textures"]) - 1, **info}
        self._list("materials").append({"pbrMetallicRoughness": {"baseColorTexture": slot}})
        return len(self.doc["materials"]) - 1

    def extension(self, name: str, required: bool = True) -> None:
        if name not in self._list("extensionsUsed"):
            self.doc["extensionsUsed"].append(name)
        if required and name not in self._list("extensionsRequired"):
            self.doc["extensionsRequired"].append(name)

    def glb(self, path: Path) -> Path:
        self.blob += b"\0" * (-len(self.blob) % 4)
        self.doc["buffers"] = [{"byteLength": len(self.blob)}, *self.doc.get("buffers", [])[1:]]
        text = json.dumps(self.doc).encode()
        text += b" " * (-len(text) % 4)
        chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
        chunks += struct.pack("<II", len(self.blob), 0x004E4942) + bytes(self.blob)
        path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks)
        return path

    def gltf(self, path: Path, bin_name: str | None = None) -> Path:
        bin_name = bin_name or path.with_suffix(".bin").name
        self.doc["buffers"] = [{"byteLength": len(self.blob), "uri": bin_name}]
        path.write_text(json.dumps(self.doc, indent=1))
        (path.parent / bin_name).write_bytes(bytes(self.blob))
        return path


def _box_gltf(**prim_kw) -> tuple[Gltf, int]:
    g = Gltf()
    v, n, uv, f = box()
    return g, g.mesh([g.primitive(v, f, n, uv, **prim_kw)])


def png_rgb(image: np.ndarray) -> bytes:
    """An 8-bit RGB PNG of an (H, W, 3) uint8 array (zlib only, no imaging library)."""
    h, w, _ = image.shape
    rows = b"".join(b"\0" + image[y].astype(np.uint8).tobytes() for y in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    head = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", head)
        + chunk(b"IDAT", zlib.compress(rows))
        + chunk(b"IEND", b"")
    )


# Four flat quadrants, by image position (glTF UVs: u right, v down): the colour a face shows says
# which part of the image its UVs read.
QUADRANTS = {
    "top left": (255, 0, 0),
    "top right": (0, 255, 0),
    "bottom left": (0, 0, 255),
    "bottom right": (255, 255, 255),
}


def quadrant_png(size: int = 16) -> bytes:
    half = size // 2
    image = np.zeros((size, size, 3), np.uint8)
    image[:half, :half], image[:half, half:] = QUADRANTS["top left"], QUADRANTS["top right"]
    image[half:, :half], image[half:, half:] = QUADRANTS["bottom left"], QUADRANTS["bottom right"]
    return png_rgb(image)


# ---------------------------------------------------------------- valid files


def write_draco(d: Path) -> Path:
    import DracoPy

    v, n, uv, f = box()
    blob = DracoPy.encode(
        v.astype(np.float64),
        f.astype(np.uint32),
        normals=n.astype(np.float64),
        tex_coord=uv.astype(np.float64),
        preserve_order=True,
    )
    ids = {a["attribute_type"]: a["unique_id"] for a in DracoPy.decode(blob).attributes}
    g = Gltf()
    view = g.view(blob)
    accessors = {}
    for key, arr in (("POSITION", v), ("NORMAL", n), ("TEXCOORD_0", uv)):
        entry = {"componentType": FLOAT, "count": len(arr), "type": _TYPE[arr.shape[1]]}
        if key == "POSITION":
            entry["min"], entry["max"] = v.min(0).tolist(), v.max(0).tolist()
        g._list("accessors").append(entry)
        accessors[key] = len(g.doc["accessors"]) - 1
    g._list("accessors").append({"componentType": UINT, "count": f.size, "type": "SCALAR"})
    ext = {"bufferView": view, "attributes": {"POSITION": ids[0], "NORMAL": ids[1], "TEXCOORD_0": ids[3]}}
    prim = {"attributes": accessors, "indices": len(g.doc["accessors"]) - 1}
    prim["extensions"] = {"KHR_draco_mesh_compression": ext}
    g.scene([g.node(mesh=g.mesh([prim]))])
    g.extension("KHR_draco_mesh_compression")
    return g.glb(d / "draco.glb")


def write_meshopt(d: Path) -> Path:
    import meshopt

    v, n, uv, f = box()
    g = Gltf()
    g.doc["buffers"] = [{}, {"byteLength": 0, "extensions": {"EXT_meshopt_compression": {"fallback": True}}}]
    fallback = 0

    def compressed(rows: np.ndarray, mode: str, stride: int) -> int:
        nonlocal fallback
        data = meshopt.encode_gltf_buffer(rows, mode)
        g.blob += b"\0" * (-len(g.blob) % 4)
        ext = {"buffer": 0, "byteOffset": len(g.blob), "byteLength": len(data), "byteStride": stride}
        ext.update(count=len(rows), mode=mode)
        g.blob += data
        entry = {"buffer": 1, "byteOffset": fallback, "byteLength": len(rows) * stride}
        if mode == "ATTRIBUTES":
            entry["byteStride"] = stride
        entry["extensions"] = {"EXT_meshopt_compression": ext}
        fallback += len(rows) * stride
        g._list("bufferViews").append(entry)
        return len(g.doc["bufferViews"]) - 1

    def accessor(view: int, component: int, kind: str, count: int, **extra) -> int:
        g._list("accessors").append(
            {"bufferView": view, "componentType": component, "count": count, "type": kind, **extra}
        )
        return len(g.doc["accessors"]) - 1

    bounds = {"min": v.min(0).tolist(), "max": v.max(0).tolist()}
    attributes = {
        "POSITION": accessor(
            compressed(np.ascontiguousarray(v), "ATTRIBUTES", 12), FLOAT, "VEC3", len(v), **bounds
        ),
        "NORMAL": accessor(compressed(np.ascontiguousarray(n), "ATTRIBUTES", 12), FLOAT, "VEC3", len(v)),
        "TEXCOORD_0": accessor(compressed(np.ascontiguousarray(uv), "ATTRIBUTES", 8), FLOAT, "VEC2", len(v)),
    }
    tri = f.astype(np.uint32).reshape(-1)
    indices = accessor(compressed(tri, "TRIANGLES", 4), UINT, "SCALAR", len(tri))
    g.scene([g.node(mesh=g.mesh([{"attributes": attributes, "indices": indices}]))])
    g.doc["buffers"][1]["byteLength"] = fallback
    g.extension("EXT_meshopt_compression")
    return g.glb(d / "meshopt.glb")


def write_quantized(d: Path) -> Path:
    """KHR_mesh_quantization as gltfpack writes it: int16 positions dequantized by the node."""
    v, n, uv, f = box()
    step = 1 / 8192  # the node scales the integers back
    g = Gltf()
    attributes = {
        "POSITION": g.position(np.round(v / step), SHORT),
        "NORMAL": g.accessor(np.round(n * 127), BYTE, normalized=True),
        "TEXCOORD_0": g.accessor(np.round(uv * 65535), USHORT, normalized=True),
    }
    mesh = g.mesh(
        [{"attributes": attributes, "indices": g.accessor(f.reshape(-1).astype(np.uint16), USHORT)}]
    )
    g.scene([g.node(mesh=mesh, scale=[step] * 3)])
    g.extension("KHR_mesh_quantization")
    return g.glb(d / "quantized.glb")


def _ribbon(length: int = 12) -> np.ndarray:
    """Strip order: (0,0), (0,1), (1,0), (1,1), ... a 1-wide ribbon of the given length."""
    return np.array([[i // 2, i % 2, 0.0] for i in range(2 * (length + 1))], np.float32)


def write_strip(d: Path) -> Path:
    v = _ribbon()
    g = Gltf()
    g.scene([g.node(mesh=g.mesh([g.primitive(v, np.arange(len(v)), mode=5)]))])
    return g.glb(d / "strip.glb")


FAN_SIDES = 64


def write_fan(d: Path) -> Path:
    t = np.linspace(0, 2 * np.pi, FAN_SIDES + 1)
    v = np.concatenate([[[0, 0, 0]], np.c_[np.cos(t), np.sin(t), np.zeros_like(t)]]).astype(np.float32)
    g = Gltf()
    fan = {"attributes": {"POSITION": g.position(v)}, "mode": 6}  # no indices: drawn in vertex order
    g.scene([g.node(mesh=g.mesh([fan]))])
    return g.glb(d / "fan.glb")


def write_mirrored_instanced(d: Path) -> Path:
    """One box mesh used by three nodes under a parent: plain, mirrored in x, scaled (2, 1, 0.5)."""
    g, mesh = _box_gltf()
    plain = g.node(mesh=mesh, translation=[3, 0, 0], name="plain")
    mirrored = g.node(mesh=mesh, translation=[-3, 0, 0], scale=[-1, 1, 1], name="mirrored")
    scaled = g.node(mesh=mesh, translation=[0, 3, 0], scale=[2, 1, 0.5], name="scaled")
    g.scene([g.node(children=[plain, mirrored, scaled], rotation=[0, 0.3826834, 0, 0.9238795])])
    return g.gltf(d / "mirrored_instanced.gltf")


# the scaled box (2, 1, 0.5) x (2, 1, 0.5) = (4, 1, 0.25)
MIRRORED_AREA = 2 * BOX_AREA + 2 * (4 * 1 + 4 * 0.25 + 1 * 0.25)


def write_mirrored_no_normals(d: Path) -> Path:
    """The same box mesh without NORMAL, plain and mirrored: normals come from the winding."""
    g = Gltf()
    v, _, uv, f = box()
    mesh = g.mesh([g.primitive(v, f, uv=uv)])
    g.scene(
        [
            g.node(mesh=mesh, translation=[2, 0, 0]),
            g.node(mesh=mesh, translation=[-2, 0, 0], scale=[-1, 1, 1]),
        ]
    )
    return g.glb(d / "mirrored_no_normals.glb")


def write_gpu_instancing(d: Path) -> Path:
    g, mesh = _box_gltf()
    offsets = g.accessor(np.array([[0, 0, 0], [3, 0, 0], [0, 0, 3]], np.float32))
    g.scene(
        [g.node(mesh=mesh, extensions={"EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": offsets}}})]
    )
    g.extension("EXT_mesh_gpu_instancing")
    return g.glb(d / "gpu_instancing.glb")


GRID = 300  # 90,000 vertices: indices need 32 bits


def write_big_indices(d: Path) -> Path:
    x, y = np.meshgrid(np.linspace(0, 10, GRID), np.linspace(0, 10, GRID))
    v = np.c_[x.ravel(), np.zeros(GRID * GRID), y.ravel()].astype(np.float32)
    k = np.arange(GRID * GRID).reshape(GRID, GRID)[:-1, :-1].ravel()
    f = np.concatenate([np.c_[k, k + GRID, k + 1], np.c_[k + 1, k + GRID, k + GRID + 1]])
    g = Gltf()
    g.scene([g.node(mesh=g.mesh([g.primitive(v, f)]))])
    return g.glb(d / "big_indices.glb")


def write_two_uv_sets(d: Path) -> Path:
    v, n, uv, f = box()
    g = Gltf()
    second = g.accessor((uv * 0.5 + 0.25).astype(np.float32))
    g.scene([g.node(mesh=g.mesh([g.primitive(v, f, n, uv, TEXCOORD_1=second)]))])
    return g.glb(d / "two_uv_sets.glb")


def write_partial_uvs(d: Path) -> Path:
    """Two boxes in one mesh, the first primitive with UVs and the second without: the whole mesh
    is unwrapped anew."""
    v, n, uv, f = box()
    g = Gltf()
    with_uv, without = g.primitive(v, f, n, uv.astype(np.float32)), g.primitive(v + [3, 0, 0], f, n)
    g.scene([g.node(mesh=g.mesh([with_uv, without]))])
    return g.glb(d / "partial_uvs.glb")


def write_base_color_on_texcoord_1(d: Path) -> Path:
    """The box whose base colour reads TEXCOORD_1 (the bottom-right quadrant); TEXCOORD_0 points
    at the top-left one."""
    v, n, uv, f = box()
    g = Gltf()
    second = g.accessor((uv * 0.4 + 0.55).astype(np.float32))
    prim = g.primitive(v, f, n, (uv * 0.4 + 0.05).astype(np.float32), TEXCOORD_1=second)
    prim["material"] = g.base_color(quadrant_png(), texCoord=1)
    g.scene([g.node(mesh=g.mesh([prim]))])
    return g.glb(d / "base_color_texcoord_1.glb")


def write_texture_transform(d: Path) -> Path:
    """The box whose base colour's KHR_texture_transform (scale 0.4, a quarter turn, an offset)
    moves every UV into the bottom-right quadrant; read untransformed they span all four, and
    with the rotation's sign wrong they land top right."""
    v, n, uv, f = box()
    g = Gltf()
    prim = g.primitive(v, f, n, uv.astype(np.float32))
    transform = {"offset": [0.55, 0.95], "rotation": float(np.pi / 2), "scale": [0.4, 0.4]}
    prim["material"] = g.base_color(quadrant_png(), extensions={"KHR_texture_transform": transform})
    g.extension("KHR_texture_transform", required=False)
    g.scene([g.node(mesh=g.mesh([prim]))])
    return g.glb(d / "texture_transform.glb")


def write_gltf_zip(d: Path, name: str = "asset_gltf.zip") -> Path:
    """A download as Sketchfab gives it: chair/scene.gltf, its scene.bin and a texture under
    chair/textures/, with macOS clutter beside them (``__MACOSX/``, ``.DS_Store``)."""
    import zipfile

    v, n, uv, f = box()
    g = Gltf()
    prim = g.primitive(v, f, n, uv.astype(np.float32))
    g.doc["images"] = [{"uri": "textures/base.png"}]
    g.doc["textures"] = [{"source": 0}]
    g.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    prim["material"] = 0
    g.scene([g.node(mesh=g.mesh([prim]))])
    g.blob += b"\0" * (-len(g.blob) % 4)
    g.doc["buffers"] = [{"byteLength": len(g.blob), "uri": "scene.bin"}]
    path = d / name
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("chair/scene.gltf", json.dumps(g.doc, indent=1))
        z.writestr("chair/scene.bin", bytes(g.blob))
        z.writestr("chair/textures/base.png", quadrant_png())
        z.writestr("__MACOSX/chair/._scene.gltf", b"\0\5\26\7")
        z.writestr("chair/.DS_Store", b"junk")
    return path


def _write_obj_polygons(path: Path, v: np.ndarray, polygons: list[list[int]], comment: str) -> Path:
    lines = [f"# {comment}", *(f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v)]
    lines += ["f " + " ".join(str(i + 1) for i in p) for p in polygons]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_obj_star(d: Path) -> Path:
    v, polygons, _ = star_prism()
    return _write_obj_polygons(
        d / "star_prism.obj", v, polygons, "a 66-sided concave polygon, as CAD exporters write it"
    )


def write_obj_relative_star(d: Path) -> Path:
    """The star cap alone with negative (relative) indices and v/vt/vn corners."""
    xy = star()
    n = len(xy)
    lines = [f"v {x:.9g} {y:.9g} 0" for x, y in xy]
    lines += [f"vt {(x + 1) / 2:.6f} {(y + 1) / 2:.6f}" for x, y in xy]
    lines += ["vn 0 0 1"]
    lines += ["f " + " ".join(f"{i - n}/{i - n}/-1" for i in range(n))]
    (d / "star_relative.obj").write_text("\n".join(lines) + "\n")
    return d / "star_relative.obj"


def write_obj_repeated_loop(d: Path) -> Path:
    """A unit square whose face line goes round its loop twice, and a concave dart quad."""
    text = (
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
        "v 3 0 0\nv 4 2 0\nv 3 1 0\nv 2 2 0\n"
        "f 1 2 3 4 1 2 3 4\n"
        "f 5 6 7 8\n"
    )
    (d / "repeated_loop.obj").write_text(text)
    return d / "repeated_loop.obj"


# square 1 + dart (3,0) (4,2) (3,1) (2,2): shoelace = 1
REPEATED_LOOP_AREA = 1.0 + 1.0


def star_hole() -> tuple[np.ndarray, list[int], float]:
    """The washer's top cap alone, flat at z = 0: one 78-corner bridge polygon. ``(v_pos, face, area)``.

    Dropping its repeated corners (the old reading) leaves 1.7 % of it uncovered."""
    v, polygons, _ = star_washer()
    n = len(v) // 2
    xy = v[:n, :2]
    return v[:n], polygons[0][::-1], polygon_area(xy[:66]) - polygon_area(xy[66:])


def write_obj_hole(d: Path) -> Path:
    """The star cap with a hole as one OBJ face, ``v/vt`` corners (planar UVs)."""
    v, face, _ = star_hole()
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v]
    lines += [f"vt {(x + 1) / 2:.6f} {(y + 1) / 2:.6f}" for x, y, _ in v]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}" for i in face)]
    (d / "star_hole.obj").write_text("\n".join(lines) + "\n")
    return d / "star_hole.obj"


def write_ply_hole(d: Path) -> Path:
    v, face, _ = star_hole()
    return _write_ply_polygons(d / "star_hole.ply", v, [face])


def write_obj_washer(d: Path) -> Path:
    v, polygons, _ = star_washer()
    comment = "caps with a hole, each one bridge polygon (corners 1 and 67 twice)"
    return _write_obj_polygons(d / "star_washer.obj", v, polygons, comment)


def write_ply_star(d: Path) -> Path:
    """The star prism as a binary little-endian PLY with polygon faces."""
    return _write_ply_polygons(d / "star_prism.ply", *star_prism()[:2])


def _write_ply_polygons(path: Path, v: np.ndarray, polygons: list[list[int]]) -> Path:
    head = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        f"element face {len(polygons)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    body = v.astype("<f4").tobytes()
    for p in polygons:
        body += struct.pack("<B", len(p)) + np.asarray(p, "<i4").tobytes()
    path.write_bytes(head.encode() + body)
    return path


# ---------------------------------------------------------------- broken files


def write_gltf1(d: Path) -> Path:
    doc = {
        "asset": {"version": "1.0"},
        "meshes": {"box": {"primitives": [{"attributes": {"POSITION": "acc_pos"}, "indices": "acc_idx"}]}},
        "accessors": {"acc_pos": {"bufferView": "bv", "componentType": FLOAT, "count": 3, "type": "VEC3"}},
    }
    (d / "version1.gltf").write_text(json.dumps(doc))
    return d / "version1.gltf"


def write_bad_index(d: Path) -> Path:
    v, n, uv, f = box()
    f = f.copy()
    f[3, 1] = 255
    g = Gltf()
    g.scene([g.node(mesh=g.mesh([g.primitive(v, f, n, uv)]))])
    return g.glb(d / "bad_index.glb")


def write_missing_buffer(d: Path) -> Path:
    g, mesh = _box_gltf()
    g.scene([g.node(mesh=mesh)])
    path = g.gltf(d / "missing_buffer.gltf", "geometry.bin")
    (d / "geometry.bin").unlink()
    return path


def write_wrong_type(d: Path) -> Path:
    g, mesh = _box_gltf()
    g.scene([g.node(mesh=mesh)])
    g.doc["accessors"][0]["count"] = "24"
    return g.gltf(d / "wrong_type.gltf")


def write_points(d: Path) -> Path:
    g = Gltf()
    pts = np.random.default_rng(0).normal(size=(40, 3)).astype(np.float32)
    g.scene([g.node(mesh=g.mesh([{"attributes": {"POSITION": g.position(pts)}, "mode": 0}]))])
    return g.glb(d / "points.glb")


def write_unknown_extension(d: Path) -> Path:
    g, mesh = _box_gltf()
    g.scene([g.node(mesh=mesh)])
    g.extension("EXT_future_geometry")
    return g.glb(d / "unknown_extension.glb")


def write_damaged_draco(d: Path) -> Path:
    (d / "damaged").mkdir(exist_ok=True)
    path = write_draco(d / "damaged")
    data = bytearray(path.read_bytes())
    start = data.find(b"DRACO")
    data[start + 12 : start + 60] = b"\xff" * 48
    out = d / "damaged_draco.glb"
    out.write_bytes(bytes(data))
    path.unlink()
    (d / "damaged").rmdir()
    return out


def write_obj_bad_index(d: Path) -> Path:
    (d / "bad_index.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 255\n")
    return d / "bad_index.obj"


def write_ply_bad_index(d: Path) -> Path:
    head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
    head += "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
    (d / "bad_index.ply").write_text(head + "0 0 0\n1 0 0\n0 1 0\n3 0 1 255\n")
    return d / "bad_index.ply"


def write_cut_stl(d: Path) -> Path:
    v, _, _, f = box()
    tri = v[f]
    body = b"".join(struct.pack("<12fH", 0, 0, 0, *t.ravel(), 0) for t in tri)
    data = b"\0" * 80 + struct.pack("<I", len(tri)) + body
    (d / "cut.stl").write_bytes(data[: len(data) // 2])
    return d / "cut.stl"


_, _, STAR_PRISM_AREA = star_prism()
_, _, STAR_WASHER_AREA = star_washer()
_, _, STAR_HOLE_AREA = star_hole()
STAR_CAP_AREA = polygon_area(star())

CORPUS = [
    CorpusFile("draco.glb", write_draco, BOX_AREA, needs="DracoPy"),
    CorpusFile("meshopt.glb", write_meshopt, BOX_AREA, needs="meshopt"),
    CorpusFile("quantized.glb", write_quantized, BOX_AREA),
    CorpusFile("strip.glb", write_strip, 12.0),
    CorpusFile("fan.glb", write_fan, 0.5 * FAN_SIDES * np.sin(2 * np.pi / FAN_SIDES)),
    CorpusFile("mirrored_instanced.gltf", write_mirrored_instanced, MIRRORED_AREA),
    CorpusFile("mirrored_no_normals.glb", write_mirrored_no_normals, 2 * BOX_AREA),
    CorpusFile("gpu_instancing.glb", write_gpu_instancing, 3 * BOX_AREA),
    CorpusFile("big_indices.glb", write_big_indices, 100.0),
    CorpusFile("two_uv_sets.glb", write_two_uv_sets, BOX_AREA),
    CorpusFile("partial_uvs.glb", write_partial_uvs, 2 * BOX_AREA),
    CorpusFile("base_color_texcoord_1.glb", write_base_color_on_texcoord_1, BOX_AREA, colour="bottom right"),
    CorpusFile("texture_transform.glb", write_texture_transform, BOX_AREA, colour="bottom right"),
    CorpusFile("asset_gltf.zip", write_gltf_zip, BOX_AREA),
    CorpusFile("star_prism.obj", write_obj_star, STAR_PRISM_AREA),
    CorpusFile("star_relative.obj", write_obj_relative_star, STAR_CAP_AREA),
    CorpusFile("repeated_loop.obj", write_obj_repeated_loop, REPEATED_LOOP_AREA),
    CorpusFile("star_prism.ply", write_ply_star, STAR_PRISM_AREA),
    CorpusFile("star_washer.obj", write_obj_washer, STAR_WASHER_AREA),
    CorpusFile("star_hole.obj", write_obj_hole, STAR_HOLE_AREA),
    CorpusFile("star_hole.ply", write_ply_hole, STAR_HOLE_AREA),
    CorpusFile(
        "version1.gltf", write_gltf1, error=r"'version1.gltf' is glTF 1\.0, and only glTF 2\.0 is read"
    ),
    CorpusFile(
        "bad_index.glb",
        write_bad_index,
        error=r"index 255 in accessor \d+ \(meshes\[0\]\.primitives\[0\]\.indices\) is out of range",
    ),
    CorpusFile("missing_buffer.gltf", write_missing_buffer, error=r"needs its buffer file 'geometry\.bin'"),
    CorpusFile(
        "wrong_type.gltf",
        write_wrong_type,
        error=r"expected an integer, found a string at accessors\[0\]\.count",
    ),
    CorpusFile("points.glb", write_points, error=r"no triangle primitives \(found points \(mode 0\)\)"),
    CorpusFile(
        "unknown_extension.glb",
        write_unknown_extension,
        error=r"requires the glTF extension EXT_future_geometry",
    ),
    CorpusFile(
        "bad_index.obj", write_obj_bad_index, error=r"line 5 \('f 1 2 255'\) uses vertex 255, but only 3"
    ),
    CorpusFile("bad_index.ply", write_ply_bad_index, error=r"face 0 uses a vertex index outside 0\.\.2"),
    CorpusFile(
        "cut.stl", write_cut_stl, error=r"is truncated or not an STL file: its header declares 12 triangles"
    ),
    CorpusFile(
        "damaged_draco.glb", write_damaged_draco, error=r"the Draco data does not decode", needs="DracoPy"
    ),
]


def write_corpus(d: Path) -> dict[str, Path]:
    """Write every file the installed modules can make; name -> path to load."""
    import importlib.util

    d.mkdir(parents=True, exist_ok=True)
    return {c.name: c.write(d) for c in CORPUS if c.needs is None or importlib.util.find_spec(c.needs)}


if __name__ == "__main__":
    for name, path in write_corpus(Path(sys.argv[1])).items():
        print(name, path)
