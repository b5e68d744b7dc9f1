"""Sample assets built by code: the bundled vase with a known material baked onto it, so a graph
that needs a textured mesh (the relight preview) opens ready to run on a fresh install."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..mesh.triangle_mesh import Mesh
from ..mesh.vase import vase_mesh
from .bake import bake_field, ensure_uv
from .procedural import ProceduralField

# The demo's and the reference-images workflow's sample material.
VASE_MATERIAL = ProceduralField("stripes", 5.0, roughness=0.35, metallic=0.0)


def textured_vase(resolution: int = 512) -> Mesh:
    """The sample vase (:func:`flashtex.mesh.vase.vase_mesh`) unwrapped, with its stripes baked
    into a ``resolution`` squared base-colour and metallic-roughness texture, as a textured file
    loads.

    Returns:
        A :class:`Mesh` with ``v_uv``, ``texture`` (R, R, 3) linear and ``roughness_metallic``
        (R, R, 2).
    """
    mesh = ensure_uv(vase_mesh(), "auto", resolution)
    maps = bake_field(mesh, VASE_MATERIAL, resolution)
    rm = np.concatenate([maps.roughness, maps.metallic], axis=-1)
    return replace(
        mesh, name="textured vase", texture=maps.albedo, roughness_metallic=rm, normal_map=maps.normal
    )
