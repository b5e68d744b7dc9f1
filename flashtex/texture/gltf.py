"""Write a baked mesh as a binary glTF 2.0 file (GLB) with a metallic-roughness PBR material.

What is written, per the glTF 2.0 specification:

* POSITION, NORMAL, TANGENT (xyz + handedness w, :mod:`flashtex.mesh.tangents`), TEXCOORD_0 (glTF
  convention, as stored), uint32 indices; positions mapped back to the source file's units and
  placement with ``Mesh.to_world`` (glTF axes, +Y up), normals (``flashtex.mesh.normals.mesh_normals``:
  the loaded file's own, or crease-split) and tangents with its linear part (inverse transpose
  for normals), renormalised.
* ``baseColorTexture``: albedo encoded to sRGB 8-bit PNG (glTF says base colour is sRGB).
* ``metallicRoughnessTexture``: linear PNG, G = roughness, B = metallic (R unused, 255).
* ``normalTexture``: linear PNG, tangent-space normal encoded as ``0.5 * n + 0.5``.
"""

from __future__ import annotations

import io
import json
import os
import struct

import numpy as np

from ..core.color import linear_to_srgb
from ..mesh.normals import mesh_normals
from ..mesh.tangents import vertex_tangents
from .bake import BakedMesh

_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_FLOAT, _UNSIGNED_INT = 5126, 5125
_LINEAR, _LINEAR_MIPMAP_LINEAR, _REPEAT = 9729, 9987, 10497


def encode_maps(baked: BakedMesh) -> dict[str, np.ndarray]:
    """The three 8-bit images the GLB stores, each (R, R, 3) uint8.

    Returns:
        ``{"base_color": sRGB albedo, "metallic_roughness": (255, roughness, metallic),
        "normal": 0.5 n + 0.5}``.
    """
    maps = baked.maps

    def to_u8(x: np.ndarray) -> np.ndarray:
        return np.clip(np.round(x * 255.0), 0, 255).astype(np.uint8)

    mr = np.concatenate([np.ones_like(maps.roughness), maps.roughness, maps.metallic], axis=-1)
    return {
        "base_color": to_u8(linear_to_srgb(maps.albedo)),
        "metallic_roughness": to_u8(mr),
        "normal": to_u8(0.5 * maps.normal + 0.5),
    }


def _png(image: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(image, "RGB").save(buf, format="PNG", compress_level=4)
    return buf.getvalue()


def glb_bytes(baked: BakedMesh, name: str | None = None, extras: dict | None = None) -> bytes:
    """Serialise ``baked`` to GLB bytes.

    Args:
        baked: mesh with UVs plus maps.
        name: mesh and material name (default: the mesh's name).
        extras: JSON-serialisable metadata stored in ``asset.extras`` (e.g. the prompt).

    Raises:
        ValueError: the mesh has no UVs or ``to_world`` mirrors (negative determinant).
    """
    mesh = baked.mesh
    if mesh.v_uv is None:
        raise ValueError("the mesh has no UVs; bake it first")
    linear = mesh.to_world[:3, :3]
    if np.linalg.det(linear) <= 0:
        raise ValueError("to_world must not mirror or collapse the mesh")
    v_nrm_local = mesh_normals(mesh)
    tangent_local = vertex_tangents(mesh.v_pos, v_nrm_local, mesh.v_uv, mesh.t_pos_idx)
    pos = mesh.v_pos.astype(np.float64) @ linear.T + mesh.to_world[:3, 3]
    nrm = v_nrm_local.astype(np.float64) @ np.linalg.inv(linear)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-20)
    tan = tangent_local[:, :3].astype(np.float64) @ linear.T
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-20)
    tangent = np.concatenate([tan, tangent_local[:, 3:]], axis=1)

    chunks: list[bytes] = []
    views: list[dict] = []

    def add_view(data: bytes, target: int | None = None) -> int:
        offset = sum(len(c) for c in chunks)
        view = {"buffer": 0, "byteOffset": offset, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        chunks.append(data + b"\0" * (-len(data) % 4))
        views.append(view)
        return len(views) - 1

    accessors: list[dict] = []

    def add_accessor(array: np.ndarray, kind: str, component: int, target: int, bounds: bool = False) -> int:
        acc = {
            "bufferView": add_view(array.tobytes(), target),
            "componentType": component,
            "count": int(array.shape[0]),
            "type": kind,
        }
        if bounds:
            acc["min"] = array.min(axis=0).tolist()
            acc["max"] = array.max(axis=0).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    f32 = np.float32
    attributes = {
        "POSITION": add_accessor(pos.astype(f32), "VEC3", _FLOAT, _ARRAY_BUFFER, bounds=True),
        "NORMAL": add_accessor(nrm.astype(f32), "VEC3", _FLOAT, _ARRAY_BUFFER),
        "TANGENT": add_accessor(tangent.astype(f32), "VEC4", _FLOAT, _ARRAY_BUFFER),
        "TEXCOORD_0": add_accessor(mesh.v_uv.astype(f32), "VEC2", _FLOAT, _ARRAY_BUFFER),
    }
    indices = add_accessor(
        mesh.t_pos_idx.astype(np.uint32).reshape(-1), "SCALAR", _UNSIGNED_INT, _ELEMENT_ARRAY_BUFFER
    )
    images = encode_maps(baked)
    image_ids = {}
    for i, key in enumerate(("base_color", "metallic_roughness", "normal")):
        image_ids[key] = i
        add_view(_png(images[key]))
    name = name or mesh.name
    doc = {
        "asset": {"version": "2.0", "generator": "FlashTex node pack"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [
            {"name": name, "primitives": [{"attributes": attributes, "indices": indices, "material": 0}]}
        ],
        "materials": [
            {
                "name": f"{name}_pbr",
                "pbrMetallicRoughness": {
                    "baseColorTexture": {"index": 0},
                    "metallicRoughnessTexture": {"index": 1},
                    "metallicFactor": 1.0,
                    "roughnessFactor": 1.0,
                },
                "normalTexture": {"index": 2},
                # Rendered two-sided (open meshes show their inside), so viewers must not cull.
                "doubleSided": True,
            }
        ],
        "samplers": [
            {"magFilter": _LINEAR, "minFilter": _LINEAR_MIPMAP_LINEAR, "wrapS": _REPEAT, "wrapT": _REPEAT}
        ],
        "textures": [
            {"sampler": 0, "source": image_ids[k]} for k in ("base_color", "metallic_roughness", "normal")
        ],
        "images": [
            {"bufferView": len(views) - 3 + i, "mimeType": "image/png", "name": f"{name}_{k}"}
            for i, k in enumerate(("base_color", "metallic_roughness", "normal"))
        ],
        "accessors": accessors,
        "bufferViews": views,
    }
    binary = b"".join(chunks)
    doc["buffers"] = [{"byteLength": len(binary)}]
    if extras:
        doc["asset"]["extras"] = extras
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    total = 12 + 8 + len(text) + 8 + len(binary)
    return b"".join(
        [
            struct.pack("<4sII", b"glTF", 2, total),
            struct.pack("<I4s", len(text), b"JSON"),
            text,
            struct.pack("<I4s", len(binary), b"BIN\0"),
            binary,
        ]
    )


def write_glb(baked: BakedMesh, path: str | os.PathLike, **kwargs) -> str:
    """Write :func:`glb_bytes` to ``path`` (atomically: a partial file never replaces a good one)."""
    path = os.fspath(path)
    data = glb_bytes(baked, **kwargs)  # before touching the disk: a failure leaves no file
    tmp = path + ".part"
    try:
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path
