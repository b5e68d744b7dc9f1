"""A glTF 2.0 file (``.gltf`` or ``.glb``) checked and rewritten as a plain GLB.

What artists download is rarely the plain glTF a reader expects: Sketchfab, three.js pipelines
and gltf-transform compress geometry with Draco (``KHR_draco_mesh_compression``) or meshoptimizer
(``EXT_meshopt_compression``), gltfpack stores normalized integers (``KHR_mesh_quantization``),
exporters write triangle strips and fans, and ``EXT_mesh_gpu_instancing`` repeats one mesh many
times. :func:`plain_glb` reads all of that and writes one GLB with only core glTF 2.0: every
primitive as float32 ``POSITION`` / ``NORMAL`` / ``TEXCOORD_0`` / ``COLOR_0`` and uint32 triangle
indices (mode 4), images embedded, the node hierarchy and materials as they were. ``TEXCOORD_0``
is the set the primitive's material reads, ``KHR_texture_transform`` applied
(:mod:`flashtex.mesh.gltf_uv`).

A file that is not valid is refused with one :class:`MeshError` naming the file, the cause and
where it is, as a JSON path (``meshes[0].primitives[1].indices``): glTF 1.0, an index out of
range in an accessor, a missing or short buffer, a wrong type, a required extension that cannot
be decoded. Buffers and images are read only from inside the file's own folder.

Conventions: accessors are read as the glTF 2.0 specification says (little-endian, ``byteStride``,
sparse substitution, ``normalized`` integers mapped to [0, 1] or [-1, 1]); strips and fans are
unrolled with the specification's winding, so every triangle faces as the file means.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from .glb import MAGIC, GlbBuilder, split_glb
from .gltf_buffers import Accessors, Buffers, Views, to_float
from .gltf_doc import GltfDoc, json_type, version_one
from .gltf_materials import carry_materials, embed_images
from .gltf_nodes import scene_nodes
from .gltf_uv import UvSource, apply_affine, material_source
from .triangle_mesh import MeshError

MODES = {
    0: "points",
    1: "lines",
    2: "line loop",
    3: "line strip",
    4: "triangles",
    5: "triangle strip",
    6: "triangle fan",
}


TRIANGLE_MODES = (4, 5, 6)


_ATTRIBUTES = {"POSITION": 3, "NORMAL": 3, "TEXCOORD_0": 2, "COLOR_0": None}


# Extensions that change nothing the pack reads from geometry (materials, lights, image formats):
# a file may require them and still be read.
_HARMLESS = (
    "KHR_materials_",
    "KHR_texture_",
    "KHR_lights_punctual",
    "EXT_texture_",
    "KHR_xmp",
    "KHR_animation",
)


DECODED = (
    "KHR_draco_mesh_compression",
    "EXT_meshopt_compression",
    "KHR_mesh_quantization",
    "EXT_mesh_gpu_instancing",
)


_DRACO_FIX = "install DracoPy (pip install DracoPy) or re-export it from Blender with Draco compression off"


def read_gltf(path: str) -> tuple[dict, bytes | None]:
    """The JSON of a ``.gltf`` or ``.glb`` file and a GLB's binary chunk (None for ``.gltf``).

    Raises:
        MeshError: not glTF, truncated, or glTF 1.0.
    """
    name = os.path.basename(path)
    with open(path, "rb") as f:
        data = f.read()
    binary = None
    if data[:4] == MAGIC:
        text, binary = split_glb(data, name)
    elif path.lower().endswith(".glb"):
        raise MeshError(
            f"{name!r} does not start with the GLB magic 'glTF'; it is not a GLB file (or it is truncated)"
        )
    else:
        text = data
    try:
        doc = json.loads(text.decode("utf-8-sig"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise MeshError(f"{name!r} is not valid JSON ({exc}); export it again") from exc
    if isinstance(doc, dict):
        asset = doc.get("asset")
        version = str(asset.get("version", "")) if isinstance(asset, dict) else ""
        if version.startswith("1") or isinstance(doc.get("meshes"), dict):
            raise version_one(name)
    return doc, binary


def plain_glb(path: str | os.PathLike, notes: list[str] | None = None) -> bytes:
    """Read a ``.gltf`` / ``.glb`` file and write it as a GLB that uses only core glTF 2.0.

    Args:
        path: the file; its ``.bin`` buffers and images must lie in its folder or below.
        notes: when given, each primitive whose UVs came from another set than ``TEXCOORD_0``, or
            were moved by a texture transform, appends where they came from
            (:meth:`~flashtex.mesh.gltf_uv.UvSource.describe`).

    Returns:
        The bytes of a GLB: the default scene's node hierarchy (``EXT_mesh_gpu_instancing``
        expanded into child nodes), each mesh's triangle primitives (modes 4, 5, 6; Draco and
        meshopt decoded, quantized attributes as float32; indices uint32, mode 4), its
        materials, textures and images (embedded). Points and lines are left out.

    Raises:
        MeshError: a malformed file (its message names the JSON path and the fix), a required
            extension that cannot be read, or a file with no triangle primitive at all (naming
            the modes it has).
    """
    path = os.fspath(path)
    name = os.path.basename(path)
    raw, binary = read_gltf(path)
    doc = GltfDoc(name, raw)
    _check_extensions(doc)
    folder = os.path.dirname(os.path.abspath(path))
    out = GlbBuilder()
    buffers = Buffers(doc, folder, binary)
    views = Views(doc, buffers)
    accessors = Accessors(doc, views)
    meshes, modes_seen = _meshes(doc, accessors, views, out, notes if notes is not None else [])
    if not any(meshes):
        found = ", ".join(sorted(modes_seen)) or "no primitives"
        raise MeshError(
            f"{name!r} has no triangle primitives (found {found}); a point cloud or line set cannot be "
            "textured: export a surface mesh"
        )
    images = embed_images(doc, views, folder, out)
    nodes, scene = scene_nodes(doc, accessors, meshes)
    gltf: dict[str, Any] = {"asset": {"version": "2.0", "generator": "flashtex plain_glb"}}
    gltf["meshes"] = [
        {"name": m["name"] if isinstance(m.get("name"), str) else f"mesh{i}", "primitives": p or []}
        for i, (m, p) in enumerate(zip(doc.items("meshes"), meshes, strict=True))
    ]
    gltf["nodes"], gltf["scenes"], gltf["scene"] = nodes, [{"nodes": scene}], 0
    carry_materials(doc, gltf, images)
    _material_for_uvs(gltf)
    return out.glb(gltf)


def _material_for_uvs(gltf: dict) -> None:
    """Give primitives with UVs but no material a plain white one (readers drop UVs without one)."""
    untextured = [
        p
        for m in gltf["meshes"]
        for p in m["primitives"]
        if "TEXCOORD_0" in p["attributes"] and "material" not in p
    ]
    if untextured:
        gltf.setdefault("materials", []).append({"name": "default"})
        for p in untextured:
            p["material"] = len(gltf["materials"]) - 1


def _check_extensions(doc: GltfDoc) -> None:
    required = doc.get(doc.doc, "extensionsRequired", list, "", default=[])
    for ext in required:
        if not isinstance(ext, str):
            raise doc.error("extensionsRequired", f"expected strings, found {json_type(ext)}", "re-export it")
        if ext in DECODED or ext.startswith(_HARMLESS):
            continue
        raise MeshError(
            f"{doc.name!r} requires the glTF extension {ext}, which the pack cannot read; "
            "re-export it from your 3D tool without that extension"
        )


def _draco(
    doc: GltfDoc, prim: dict, views: Views, path: str
) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """The attributes (by glTF name) and (T, 3) faces a Draco primitive decodes to."""
    epath = f"{path}.extensions.KHR_draco_mesh_compression"
    ext = doc.get(prim["extensions"], "KHR_draco_mesh_compression", dict, f"{path}.extensions")
    v = doc.index(ext, "bufferView", "bufferViews", epath)
    ids = doc.get(ext, "attributes", dict, epath)
    try:
        import DracoPy
    except ImportError as exc:
        raise MeshError(f"{doc.name!r} is compressed with KHR_draco_mesh_compression; {_DRACO_FIX}") from exc
    try:
        decoded = DracoPy.decode(views[v])
    except Exception as exc:  # DracoPy raises its own types for damaged data
        raise doc.error(
            epath, f"the Draco data does not decode ({exc})", "the file is damaged: export it again"
        ) from exc
    by_id = {a["unique_id"]: np.asarray(a["data"]) for a in getattr(decoded, "attributes", [])}
    attributes = {}
    for gname, ident in ids.items():
        if not isinstance(ident, int) or isinstance(ident, bool):
            raise doc.error(
                f"{epath}.attributes.{gname}",
                f"expected an integer, found {json_type(ident)}",
                "re-export it",
            )
        if ident in by_id:
            attributes[gname] = by_id[ident].reshape(len(by_id[ident]), -1)
    faces = getattr(decoded, "faces", None)
    return attributes, None if faces is None else np.asarray(faces).reshape(-1, 3)


def _meshes(
    doc: GltfDoc, accessors: Accessors, views: Views, out: GlbBuilder, notes: list[str]
) -> tuple[list[list[dict] | None], set[str]]:
    """Each mesh's plain primitives (None when it has no triangles) and the modes skipped."""
    result: list[list[dict] | None] = []
    skipped: set[str] = set()
    for m, mesh in enumerate(doc.items("meshes")):
        mpath = f"meshes[{m}]"
        prims = []
        for p, prim in enumerate(doc.get(mesh, "primitives", list, mpath)):
            path = f"{mpath}.primitives[{p}]"
            if not isinstance(prim, dict):
                raise doc.error(path, f"expected an object, found {json_type(prim)}", "re-export it")
            mode = doc.get(prim, "mode", int, path, default=4)
            if mode not in MODES:
                raise doc.error(f"{path}.mode", f"{mode} is not a glTF primitive mode (0-6)", "re-export it")
            if mode not in TRIANGLE_MODES:
                skipped.add(f"{MODES[mode]} (mode {mode})")
                continue
            prims.append(_primitive(doc, prim, mode, accessors, views, out, path, notes))
        result.append(prims or None)
    return result, skipped


def _uv_source(doc: GltfDoc, prim: dict, path: str) -> UvSource:
    """The UV set and transform the primitive's material reads (TEXCOORD_0 as is without one)."""
    if "material" not in prim:
        return UvSource()
    return material_source(doc.items("materials")[doc.index(prim, "material", "materials", path)])


def _primitive(
    doc: GltfDoc,
    prim: dict,
    mode: int,
    accessors: Accessors,
    views: Views,
    out: GlbBuilder,
    path: str,
    notes: list[str],
) -> dict:
    attrs = doc.get(prim, "attributes", dict, path)
    apath = f"{path}.attributes"
    if "POSITION" not in attrs:
        raise doc.error(apath, "a triangle primitive without POSITION", "re-export it")
    draco, faces = ({}, None)
    if isinstance(prim.get("extensions"), dict) and "KHR_draco_mesh_compression" in prim["extensions"]:
        draco, faces = _draco(doc, prim, views, path)
    uv = _uv_source(doc, prim, path)
    arrays: dict[str, np.ndarray] = {}
    for key, width in _ATTRIBUTES.items():
        source = uv.attribute if key == "TEXCOORD_0" else key
        if source not in attrs:
            continue
        a = doc.index(attrs, source, "accessors", apath)
        _, w, _, normalized = accessors.spec(a)
        if source in draco:
            arrays[key] = to_float(draco[source], normalized)
        else:
            arrays[key] = accessors.floats(a)
        if width is not None and arrays[key].shape[1] != width or arrays[key].shape[1] not in (2, 3, 4):
            raise doc.error(
                f"{apath}.{source}", f"{arrays[key].shape[1]} components per element", "re-export it"
            )
    if "TEXCOORD_0" in arrays and uv != UvSource():
        arrays["TEXCOORD_0"] = apply_affine(arrays["TEXCOORD_0"], uv)
        notes.append(uv.describe())
    position = arrays["POSITION"]
    n = len(position)
    if not np.isfinite(position).all():
        raise MeshError(
            f"{doc.name!r} has NaN or infinite vertex coordinates ({apath}.POSITION); "
            "repair the mesh and export it again"
        )
    for key, a in arrays.items():
        if len(a) != n:
            raise doc.error(f"{apath}.{key}", f"{len(a)} elements, but POSITION has {n}", "re-export it")
    if faces is None:
        if "indices" in prim:
            ia = doc.index(prim, "indices", "accessors", path)
            raw = accessors.raw(ia)
            if raw.dtype.kind != "u" or raw.shape[1] != 1:
                raise doc.error(
                    f"{path}.indices",
                    f"accessor {ia} holds {raw.dtype} x{raw.shape[1]}, not unsigned scalars",
                    "re-export it",
                )
            index = raw.reshape(-1).astype(np.int64)
            where = f"accessor {ia} ({path}.indices)"
        else:
            index = np.arange(n, dtype=np.int64)
            where = path
        faces = _faces(mode, index)
    else:
        where = f"the Draco data of {path}"
    if faces.size and (faces.min() < 0 or faces.max() >= n):
        bad = int(faces.max() if faces.max() >= n else faces.min())
        raise MeshError(
            f"{doc.name!r} is not a valid glTF 2.0 file: index {bad} in {where} is out of range, the "
            f"primitive has {n} vertices; the file is damaged: export it again"
        )
    entry: dict[str, Any] = {"attributes": {}, "mode": 4}
    for key, a in arrays.items():
        if key == "COLOR_0" and a.shape[1] == 3:
            a = np.concatenate([a, np.ones((n, 1), np.float32)], axis=1)
        entry["attributes"][key] = out.accessor(
            a.astype(np.float32), {2: "VEC2", 3: "VEC3", 4: "VEC4"}[a.shape[1]]
        )
    entry["indices"] = out.accessor(faces.reshape(-1).astype(np.uint32), "SCALAR")
    if "material" in prim:
        entry["material"] = doc.index(prim, "material", "materials", path)
    return entry


def _faces(mode: int, index: np.ndarray) -> np.ndarray:
    """(T, 3) triangles of an index sequence drawn in ``mode`` (4, 5 or 6), as glTF 2.0 winds them."""
    n = len(index)
    if mode == 4:
        return index[: n - n % 3].reshape(-1, 3)
    if n < 3:
        return np.zeros((0, 3), index.dtype)
    i = np.arange(n - 2)
    if mode == 5:  # odd triangles swap their first two corners to keep the winding
        even = (i % 2) == 0
        a, b = np.where(even, i, i + 1), np.where(even, i + 1, i)
        return np.stack([index[a], index[b], index[i + 2]], axis=1)
    return np.stack([index[i + 1], index[i + 2], np.full(n - 2, index[0])], axis=1)
