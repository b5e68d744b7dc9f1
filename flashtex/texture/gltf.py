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
import math
import os

import numpy as np

from ..core.color import linear_to_srgb
from ..core.paths import write_file_atomic
from ..mesh.glb import GlbBuilder
from ..mesh.normals import mesh_normals
from ..mesh.tangents import vertex_tangents
from ..mesh.triangle_mesh import Mesh
from .bake import BakedMesh

_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_LINEAR, _LINEAR_MIPMAP_LINEAR, _REPEAT = 9729, 9987, 10497
MAP_KEYS = ("base_color", "metallic_roughness", "normal")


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


def _placed(mesh: Mesh, v_nrm_local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(linear part, positions, unit normals)`` of the mesh in its file's frame (``to_world``)."""
    linear = mesh.to_world[:3, :3]
    if np.linalg.det(linear) <= 0:
        raise ValueError("to_world must not mirror or collapse the mesh")
    pos = mesh.v_pos.astype(np.float64) @ linear.T + mesh.to_world[:3, 3]
    nrm = v_nrm_local.astype(np.float64) @ np.linalg.inv(linear)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-20)
    return linear, pos, nrm


def _one_mesh(name: str, attributes: dict, indices: int) -> dict:
    """The document of one mesh of one primitive under one node, with material 0."""
    return {
        "asset": {"version": "2.0", "generator": "FlashTex node pack"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [
            {"name": name, "primitives": [{"attributes": attributes, "indices": indices, "material": 0}]}
        ],
    }


def _quaternion(r: np.ndarray) -> list[float]:
    """The unit quaternion (x, y, z, w) of a (3, 3) rotation."""
    w = math.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
    q = np.array([x, y, z, w])
    return (q / np.linalg.norm(q)).tolist()


def _add_cameras(doc: dict, cameras: list[dict] | None) -> None:
    """Append glTF perspective cameras, one node each, to the document's scene.

    ``cameras``: dicts of ``name``, ``camera_to_world`` (4, 4) rigid (glTF camera axes: looking
    down local -Z, +Y up), ``yfov_deg`` and ``aspect``."""
    for cam in cameras or []:
        m = np.asarray(cam["camera_to_world"], np.float64)
        doc.setdefault("cameras", []).append(
            {
                "name": cam["name"],
                "type": "perspective",
                "perspective": {
                    "yfov": math.radians(float(cam["yfov_deg"])),
                    "aspectRatio": float(cam["aspect"]),
                    "znear": 0.01,
                },
            }
        )
        doc["nodes"].append(
            {
                "name": cam["name"],
                "camera": len(doc["cameras"]) - 1,
                "translation": m[:3, 3].tolist(),
                "rotation": _quaternion(m[:3, :3]),
            }
        )
        doc["scenes"][0]["nodes"].append(len(doc["nodes"]) - 1)


def glb_bytes(
    baked: BakedMesh, name: str | None = None, extras: dict | None = None, cameras: list[dict] | None = None
) -> bytes:
    """Serialise ``baked`` to GLB bytes.

    Args:
        baked: mesh with UVs plus maps.
        name: mesh and material name (default: the mesh's name).
        extras: JSON-serialisable metadata stored in ``asset.extras`` (e.g. the prompt).
        cameras: glTF cameras to add (:func:`_add_cameras`), in the file's frame.

    Raises:
        ValueError: the mesh has no UVs or ``to_world`` mirrors (negative determinant).
    """
    mesh = baked.mesh
    if mesh.v_uv is None:
        raise ValueError("the mesh has no UVs; bake it first")
    v_nrm_local = mesh_normals(mesh)
    linear, pos, nrm = _placed(mesh, v_nrm_local)
    tangent_local = vertex_tangents(mesh.v_pos, v_nrm_local, mesh.v_uv, mesh.t_pos_idx)
    tan = tangent_local[:, :3].astype(np.float64) @ linear.T
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-20)
    tangent = np.concatenate([tan, tangent_local[:, 3:]], axis=1)

    out = GlbBuilder()
    f32 = np.float32
    attributes = {
        "POSITION": out.accessor(pos.astype(f32), "VEC3", _ARRAY_BUFFER, bounds=True),
        "NORMAL": out.accessor(nrm.astype(f32), "VEC3", _ARRAY_BUFFER, bounds=False),
        "TANGENT": out.accessor(tangent.astype(f32), "VEC4", _ARRAY_BUFFER, bounds=False),
        "TEXCOORD_0": out.accessor(mesh.v_uv.astype(f32), "VEC2", _ARRAY_BUFFER, bounds=False),
    }
    indices = out.accessor(mesh.t_pos_idx.astype(np.uint32).reshape(-1), "SCALAR", _ELEMENT_ARRAY_BUFFER)
    images = encode_maps(baked)
    image_views = [out.view(_png(images[k])) for k in MAP_KEYS]
    name = name or mesh.name
    doc = {
        **_one_mesh(name, attributes, indices),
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
        "textures": [{"sampler": 0, "source": i} for i in range(len(MAP_KEYS))],
        "images": [
            {"bufferView": view, "mimeType": "image/png", "name": f"{name}_{k}"}
            for view, k in zip(image_views, MAP_KEYS, strict=True)
        ],
    }
    if extras:
        doc["asset"]["extras"] = extras
    _add_cameras(doc, cameras)
    return out.glb(doc)


def plain_glb_bytes(mesh: Mesh, name: str | None = None, cameras: list[dict] | None = None) -> bytes:
    """A GLB of a mesh with no texture: positions and normals in the file's frame, the file's
    vertex colours (``COLOR_0``) when it has them, one plain material (base colour white,
    metallic 0, roughness 0.5, two-sided), and ``cameras`` (:func:`_add_cameras`)."""
    _, pos, nrm = _placed(mesh, mesh_normals(mesh))
    out = GlbBuilder()
    f32 = np.float32
    attributes = {
        "POSITION": out.accessor(pos.astype(f32), "VEC3", _ARRAY_BUFFER, bounds=True),
        "NORMAL": out.accessor(nrm.astype(f32), "VEC3", _ARRAY_BUFFER, bounds=False),
    }
    if mesh.v_color is not None:
        attributes["COLOR_0"] = out.accessor(mesh.v_color.astype(f32), "VEC3", _ARRAY_BUFFER, bounds=False)
    indices = out.accessor(mesh.t_pos_idx.astype(np.uint32).reshape(-1), "SCALAR", _ELEMENT_ARRAY_BUFFER)
    name = name or mesh.name
    doc = {
        **_one_mesh(name, attributes, indices),
        "materials": [
            {
                "name": f"{name}_plain",
                "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.5},
                "doubleSided": True,
            }
        ],
    }
    _add_cameras(doc, cameras)
    return out.glb(doc)


def write_glb(baked: BakedMesh, path: str | os.PathLike, **kwargs) -> str:
    """Write :func:`glb_bytes` to ``path`` (atomically: a partial file never replaces a good one)."""
    path = os.fspath(path)
    write_file_atomic(path, glb_bytes(baked, **kwargs))  # made before touching the disk
    return path
