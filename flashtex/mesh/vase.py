"""The bundled default mesh, built by code so the repository ships no binary asset.

A vase: a thick-walled surface of revolution (open top: a concave inside that the outside
occludes) with a thin ring handle on its side, about 4k triangles, in file units of metres
with +Y up.
"""

from __future__ import annotations

import numpy as np

from .normalize import normalize_mesh
from .triangle_mesh import Mesh
from .weld import weld_vertices


def vase_mesh(sections: int = 64) -> Mesh:
    """The sample vase as a normalised :class:`Mesh` (no UVs; ``to_world`` gives metres).

    Args:
        sections: segments around the axis, >= 8.
    """
    import trimesh

    if sections < 8:
        raise ValueError(f"sections must be >= 8. Got {sections}")
    t = np.linspace(0.0, 1.0, 24)
    outer_r = 0.09 + 0.05 * np.sin(np.pi * (0.15 + 0.9 * t)) - 0.035 * t**2
    outer = np.stack([outer_r, 0.32 * t], axis=1)
    inner = np.stack([outer_r[::-1] - 0.008, 0.32 * t[::-1]], axis=1)[:-1]
    inner[-1, 1] = 0.012  # inner floor above the base
    profile = np.concatenate([[[0.0, 0.0]], outer, inner, [[0.0, 0.012]]])
    body = trimesh.creation.revolve(profile, sections=sections)  # around +Z
    handle = trimesh.creation.torus(0.06, 0.011, major_sections=sections // 2, minor_sections=12)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([0.13, 0.0, 0.2])
    parts = [body, handle]
    v = np.concatenate([p.vertices for p in parts])
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    f = np.concatenate([p.faces + o for p, o in zip(parts, offsets, strict=True)])
    v, f, _, _ = weld_vertices(v, f)
    v_norm, to_world = normalize_mesh(v, up_axis="+Z")
    return Mesh(v_norm, f, None, to_world, "vase")
