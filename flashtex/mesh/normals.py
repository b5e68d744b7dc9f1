"""Vertex normals: smooth ones, and ones split at creases so hard edges stay hard.

A loaded mesh carries ``v_nrm``: the file's vertex normals when it has them, else normals split at
creases (:func:`crease_normals`), so a hard edge is a pair of vertices with one position and two
normals. :func:`mesh_normals` is what renderer, tangents and export use: ``v_nrm``, or smooth
:func:`vertex_normals` without it. Arrays are numpy, ``(V, 3)`` float32 unit vectors.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.checks import check_range, check_shape
from .triangle_mesh import Mesh
from .weld import weld_indices


def vertex_normals(v_pos: np.ndarray, t_pos_idx: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals, equal for vertices that share a position (UV seams).

    Args:
        v_pos: (V, 3) float positions.
        t_pos_idx: (F, 3) int triangle indices, counter-clockwise from outside.

    Returns:
        (V, 3) float32 unit normals; a vertex with no non-degenerate face gets +Y.
    """
    tri = v_pos[t_pos_idx].astype(np.float64)
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    # Accumulate over vertices welded by position, so the copies of a vertex on a UV seam get the
    # same normal (else every chart border would show a crease in the shading).
    keep, welded = weld_indices(v_pos, t_pos_idx)
    n_welded = np.zeros((len(keep), 3))
    for k in range(3):
        np.add.at(n_welded, welded[:, k], face_n)
    owner = np.zeros(v_pos.shape[0], dtype=np.int64)
    owner[t_pos_idx.reshape(-1)] = welded.reshape(-1)
    n = np.where(np.isin(np.arange(v_pos.shape[0]), t_pos_idx)[:, None], n_welded[owner], 0.0)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    # Isolated or degenerate vertices would give NaN; any unit vector keeps shading finite.
    n = np.where(length > 1e-20, n / np.maximum(length, 1e-20), np.array([0.0, 1.0, 0.0]))
    return n.astype(np.float32)


def mesh_normals(mesh: Mesh) -> np.ndarray:
    """(V, 3) float32 unit normals of ``mesh``: its ``v_nrm``, else smooth :func:`vertex_normals`.

    What the renderer, the tangent frames and the glTF export shade with. ``v_nrm`` is None for
    meshes built in code; :func:`load_mesh` always sets it (file normals or crease splits).
    """
    if mesh.v_nrm is not None:
        return mesh.v_nrm.astype(np.float32, copy=False)
    return vertex_normals(mesh.v_pos, mesh.t_pos_idx)


def crease_normals(
    v_pos: np.ndarray, t_pos_idx: np.ndarray, crease_angle_deg: float = 30.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split vertices at creases and give each copy the smooth normal of its side.

    An edge is sharp when the unit normals of its two triangles differ by more than
    ``crease_angle_deg`` (Blender's auto smooth, default 30 degrees), or when it is a boundary or
    non-manifold edge. Around each vertex position, the triangles joined by smooth edges form one
    fan; each fan gets one normal, the sum of its triangles' unit normals weighted by their
    corner angle at the vertex (independent of how a flat region is triangulated). Vertices that
    share a position but not a UV (seams) are joined too: a UV seam is no crease.

    Args:
        v_pos: (V, 3) float positions.
        t_pos_idx: (F, 3) int triangle indices, counter-clockwise from outside.
        crease_angle_deg: in [0, 180]; 180 smooths across every edge (one normal per position,
            as :func:`vertex_normals`), 0 gives flat shading except between coplanar triangles.

    Returns:
        ``vmapping`` (V',) int64, the input vertex of each output vertex; the (F, 3) int64
        triangles on the output vertices; (V', 3) float32 unit normals (+Y for a vertex whose
        triangles are all degenerate). Unused input vertices are dropped.

    Example:
        >>> import trimesh
        >>> box = trimesh.creation.box()
        >>> vmapping, t_pos_idx, v_nrm = crease_normals(np.asarray(box.vertices), np.asarray(box.faces))
        >>> vmapping.shape, v_nrm.shape  # 8 corners, each split into 3 faces' normals
        ((24,), (24, 3))
    """
    check_shape("v_pos", v_pos, ("V", 3))
    check_shape("t_pos_idx", t_pos_idx, ("F", 3))
    check_range("crease_angle_deg", crease_angle_deg, 0.0, 180.0)
    t = np.asarray(t_pos_idx, dtype=np.int64)
    tri = v_pos[t].astype(np.float64)
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    face_n /= np.maximum(np.linalg.norm(face_n, axis=1, keepdims=True), 1e-30)
    # Corner angles: at corner k between the edges to the two other corners.
    e1 = np.roll(tri, -1, axis=1) - tri
    e2 = np.roll(tri, 1, axis=1) - tri
    angle = np.arctan2(np.linalg.norm(np.cross(e1, e2), axis=2), (e1 * e2).sum(axis=2))
    _, pos_id = weld_indices(v_pos, t)  # (F, 3) one id per position
    if crease_angle_deg >= 180.0:
        fan = pos_id.reshape(-1)
    else:
        fan = _smooth_fans(pos_id, face_n, math.cos(math.radians(crease_angle_deg)))
    n_fan = np.zeros((int(fan.max()) + 1, 3))
    np.add.at(n_fan, fan, (face_n[:, None, :] * angle[..., None]).reshape(-1, 3))
    length = np.linalg.norm(n_fan, axis=1, keepdims=True)
    n_fan = np.where(length > 1e-20, n_fan / np.maximum(length, 1e-20), np.array([0.0, 1.0, 0.0]))
    # One output vertex per (input vertex, fan): UV-seam copies keep their UVs, fans their normal.
    width = len(n_fan)
    unique, inverse = np.unique(t.reshape(-1) * width + fan, return_inverse=True)  # (vertex, fan)
    vmapping, fan_of = np.divmod(unique, width)
    return vmapping, inverse.reshape(-1, 3).astype(np.int64), n_fan[fan_of].astype(np.float32)


def _smooth_fans(pos_id: np.ndarray, face_n: np.ndarray, cos_limit: float) -> np.ndarray:
    """(3F,) fan label per triangle corner: corners joined across smooth manifold edges."""
    num_faces = len(pos_id)
    corner = np.arange(3 * num_faces).reshape(num_faces, 3)
    a, b = pos_id.reshape(-1), np.roll(pos_id, -1, axis=1).reshape(-1)  # edge k: corner k -> k+1
    ca, cb = corner.reshape(-1), np.roll(corner, -1, axis=1).reshape(-1)
    face = np.repeat(np.arange(num_faces), 3)
    low, high = np.minimum(a, b), np.maximum(a, b)
    key = low * (int(pos_id.max()) + 1) + high  # the undirected edge between two positions
    order = np.argsort(key, kind="stable")
    key = key[order]
    start = np.ones(len(key), bool)
    start[1:] = key[1:] != key[:-1]
    run = np.cumsum(start) - 1
    count = np.bincount(run)
    # Only an edge with exactly two triangles can be smooth (boundary, non-manifold: sharp).
    first = np.flatnonzero(start & (count[run] == 2) & (low[order] != high[order]))
    e, g = order[first], order[first + 1]
    smooth = (face_n[face[e]] * face_n[face[g]]).sum(axis=1) >= cos_limit
    e, g = e[smooth], g[smooth]
    same = a[g] == a[e]  # the other triangle's edge runs the same way (flipped winding) or not
    src = np.concatenate([ca[e], cb[e]])
    dst = np.concatenate([np.where(same, ca[g], cb[g]), np.where(same, cb[g], ca[g])])
    return _components(3 * num_faces, src, dst)


def _components(n: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(n,) int64 connected-component label (its smallest node) of the graph with edges src-dst."""
    label = np.arange(n, dtype=np.int64)
    while True:
        low = np.minimum(label[src], label[dst])
        if (label[src] == low).all() and (label[dst] == low).all():
            return label
        np.minimum.at(label, src, low)
        np.minimum.at(label, dst, low)
        while True:  # pointer jumping: labels point at nodes of the same component
            jumped = label[label]
            if (jumped == label).all():
                break
            label = jumped
