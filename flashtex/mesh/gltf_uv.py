"""Which UV set a glTF material's textures read, and its ``KHR_texture_transform``, baked into UVs.

A glTF texture slot says which ``TEXCOORD_n`` it reads (``texCoord``, 0 by default) and may move
those coordinates with ``KHR_texture_transform`` (an offset, a rotation and a scale, whose own
``texCoord`` overrides the slot's). The pack keeps one UV set per vertex, so the plain GLB
(:func:`~flashtex.mesh.gltf_plain.plain_glb`) writes each primitive's ``TEXCOORD_0`` from the set
its material's base colour reads, with that slot's transform applied: the texture then maps as
the file means it without either field. The slot deciding is the base colour's, else the first
of metallic-roughness, normal, occlusion and emissive that the material has. Slots that read
another set, or the same set moved differently, cannot share those UVs and are dropped
(:func:`slot_fits`).

Conventions: UVs in the glTF convention (origin top-left, ``v`` down); the transform as the
extension's specification composes it, ``uv' = T * R * S * uv`` with ``R = [[cos r, sin r],
[-sin r, cos r]]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .gltf_doc import is_int, is_number

TRANSFORM = "KHR_texture_transform"
# The material's slots, in the order that picks the one whose UVs the primitive keeps.
SLOTS = (
    "baseColorTexture",
    "metallicRoughnessTexture",
    "normalTexture",
    "occlusionTexture",
    "emissiveTexture",
)


@dataclass(frozen=True)
class UvSource:
    """The UV set a texture slot reads and the (2, 3) affine its transform applies (None: none)."""

    texcoord: int = 0
    affine: tuple[tuple[float, ...], ...] | None = None

    @property
    def attribute(self) -> str:
        return f"TEXCOORD_{self.texcoord}"

    def describe(self) -> str:
        """Words for a log line: ``TEXCOORD_1``, or ``TEXCOORD_1 with KHR_texture_transform applied``."""
        if self.affine is None:
            return self.attribute
        return f"{self.attribute} with {TRANSFORM} applied"


def _index(x: Any) -> bool:
    return is_int(x) and x >= 0


def _number(x: Any, default: float) -> float:
    return float(x) if is_number(x) else default


def _pair(x: Any, default: tuple[float, float]) -> tuple[float, float]:
    if isinstance(x, list) and len(x) == 2:
        return _number(x[0], default[0]), _number(x[1], default[1])
    return default


def slot_source(info: Any) -> UvSource:
    """The :class:`UvSource` of one ``textureInfo`` (malformed fields read as their defaults).

    >>> slot_source({"index": 0, "texCoord": 1}).attribute
    'TEXCOORD_1'
    >>> slot_source({"index": 0, "extensions": {"KHR_texture_transform": {"scale": [2, 2]}}}).affine
    ((2.0, 0.0, 0.0), (-0.0, 2.0, 0.0))
    """
    if not isinstance(info, dict):
        return UvSource()
    texcoord = info.get("texCoord", 0)
    texcoord = texcoord if _index(texcoord) else 0
    ext = info.get("extensions")
    t = ext.get(TRANSFORM) if isinstance(ext, dict) else None
    if not isinstance(t, dict):
        return UvSource(texcoord)
    if _index(t.get("texCoord")):
        texcoord = t["texCoord"]
    ox, oy = _pair(t.get("offset"), (0.0, 0.0))
    sx, sy = _pair(t.get("scale"), (1.0, 1.0))
    r = _number(t.get("rotation"), 0.0)
    c, s = np.cos(r), np.sin(r)
    affine = ((float(c * sx), float(s * sy), ox), (float(-s * sx), float(c * sy), oy))
    if affine == ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)):  # -0.0 == 0.0
        return UvSource(texcoord)
    return UvSource(texcoord, affine)


def material_source(material: Any) -> UvSource:
    """The :class:`UvSource` a material's primitives keep: that of its first slot in :data:`SLOTS`."""
    if not isinstance(material, dict):
        return UvSource()
    pbr = material.get("pbrMetallicRoughness")
    pbr = pbr if isinstance(pbr, dict) else {}
    for key in SLOTS:
        info = pbr.get(key) if key in ("baseColorTexture", "metallicRoughnessTexture") else material.get(key)
        if isinstance(info, dict):
            return slot_source(info)
    return UvSource()


def slot_fits(info: Any, source: UvSource) -> bool:
    """Whether a slot reads the UVs ``source`` keeps (same set, same transform)."""
    return slot_source(info) == source


def apply_affine(uv: np.ndarray, source: UvSource) -> np.ndarray:
    """(N, 2) UVs moved by ``source``'s transform (the same array when it has none).

    >>> apply_affine(np.array([[1.0, 0.0]]), slot_source({"extensions": {TRANSFORM: {"offset": [0.5, 0]}}}))
    array([[1.5, 0. ]])
    """
    if source.affine is None:
        return uv
    m = np.asarray(source.affine, dtype=np.float64)
    return (np.asarray(uv, np.float64) @ m[:, :2].T + m[:, 2]).astype(uv.dtype)
