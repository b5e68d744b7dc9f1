"""Welding: vertices that share a position (and, where given, a normal and UV) made one.

Welding never merges a crease pair (one position, two normals), so hard edges survive it.
"""

from __future__ import annotations

import numpy as np


def weld_indices(
    v_pos: np.ndarray,
    t_pos_idx: np.ndarray,
    v_uv: np.ndarray | None = None,
    v_nrm: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The vertices to keep (K,) and the re-indexed triangles (F, 3) of :func:`weld_vertices`."""
    # Round so that copies written with float noise still merge: positions to 1e-7 of the extent,
    # UVs (whatever the mesh's units) to 1e-7, unit normals to 1e-5 (float32 noise is ~1e-7).
    scale = max(float(np.abs(v_pos).max()), 1e-30)
    q = np.round(v_pos / (scale * 1e-7)).astype(np.int64)
    if v_uv is not None:
        q = np.concatenate([q, np.round(v_uv / 1e-7).astype(np.int64)], axis=1)
    if v_nrm is not None:
        q = np.concatenate([q, np.round(v_nrm / 1e-5).astype(np.int64)], axis=1)
    used = np.unique(t_pos_idx)
    _, first, inverse = np.unique(q[used], axis=0, return_index=True, return_inverse=True)
    remap = np.full(len(v_pos), -1, dtype=np.int64)
    remap[used] = inverse.reshape(-1)
    return used[first], remap[t_pos_idx]


def weld_vertices(
    v_pos: np.ndarray,
    t_pos_idx: np.ndarray,
    v_uv: np.ndarray | None = None,
    v_nrm: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Merge vertices that share a position (and UV and normal, when given); drop unused ones.

    STL and some PLY files store each triangle with its own three vertices; without welding,
    an unwrap would make one chart per triangle. Vertices whose normals differ are never merged,
    so a hard edge (one position, two normals) stays hard.

    Args:
        v_pos: (V, 3) float positions; t_pos_idx: (F, 3) int indices.
        v_uv: (V, 2) float UVs or None; v_nrm: (V, 3) float unit normals or None.

    Returns:
        (V', 3) positions, (F, 3) int64 indices, (V', 2) UVs or None, (V', 3) normals or None
        (the input dtypes, rows of the first vertex of each merged group).

    Example:
        Two triangles of a square, each with its own three vertices (as STL stores them), share
        an edge once welded; with a normal each, the shared edge stays split (a crease):

        >>> v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
        >>> f = np.arange(6).reshape(2, 3)
        >>> v2, f2, _, _ = weld_vertices(v, f)
        >>> len(v2), f2.tolist()
        (4, [[0, 2, 3], [0, 3, 1]])
        >>> n = np.repeat(np.eye(3, dtype=np.float32)[[2, 1]], 3, axis=0)  # one normal per triangle
        >>> len(weld_vertices(v, f, v_nrm=n)[0])
        6
    """
    keep, t_new = weld_indices(v_pos, t_pos_idx, v_uv, v_nrm)
    return v_pos[keep], t_new, None if v_uv is None else v_uv[keep], None if v_nrm is None else v_nrm[keep]
