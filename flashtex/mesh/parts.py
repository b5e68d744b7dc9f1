"""A mesh's parts: the pieces that share no surface, found by their connected faces.

An artist's asset is usually built of separate pieces (a head, a body, a bolt), each of one
material, and a loader splits vertices along creases and UV seams, so pieces are found on the
positions, not the vertex indices: vertices at the same position (within ``tolerance`` of the
mesh's extent) are one, and faces that share a welded vertex are one part.
"""

from __future__ import annotations

import numpy as np
import torch

from ..core.checks import check_shape


def connected_labels(count: int, edges: np.ndarray) -> np.ndarray:
    """(count,) int64 component labels of a graph, numbered 0.. in order of first appearance.

    Args:
        count: the number of nodes.
        edges: (E, 2) int node pairs in [0, count).

    Example:
        >>> connected_labels(5, np.array([[0, 2], [3, 4]])).tolist()
        [0, 1, 0, 2, 2]
    """
    label = np.arange(count, dtype=np.int64)
    a, b = edges[:, 0].astype(np.int64), edges[:, 1].astype(np.int64)
    while True:
        # Hook each edge's larger root onto the smaller, then jump pointers to the roots.
        la, lb = label[a], label[b]
        low = np.minimum(la, lb)
        hooked = label.copy()
        np.minimum.at(hooked, la, low)
        np.minimum.at(hooked, lb, low)
        while True:
            jumped = hooked[hooked]
            if np.array_equal(jumped, hooked):
                break
            hooked = jumped
        if np.array_equal(hooked, label):
            break
        label = hooked
    return _renumber(label)


def face_parts(v_pos: torch.Tensor | np.ndarray, faces: torch.Tensor | np.ndarray,
               tolerance: float = 1e-6) -> np.ndarray:  # fmt: skip
    """(F,) int64 the part of each face: connected components over shared welded vertices.

    Args:
        v_pos: (V, 3) float vertex positions.
        faces: (F, 3) int vertex indices.
        tolerance: positions closer than this share of the mesh's extent are one vertex.

    Returns:
        Labels 0..K-1 in order of each part's first face.

    Example:
        Two triangles that share an edge only by position, and one apart:

        >>> v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0],
        ...               [5, 5, 5], [6, 5, 5], [5, 6, 5]], dtype=np.float32)
        >>> face_parts(v, np.array([[0, 1, 2], [3, 5, 4], [6, 7, 8]])).tolist()
        [0, 0, 1]
    """
    v = np.asarray(v_pos.detach().cpu() if isinstance(v_pos, torch.Tensor) else v_pos, dtype=np.float64)
    f = np.asarray(faces.detach().cpu() if isinstance(faces, torch.Tensor) else faces, dtype=np.int64)
    check_shape("v_pos", v, ("V", 3))
    check_shape("faces", f, ("F", 3))
    if len(f) == 0:
        return np.zeros(0, dtype=np.int64)
    extent = float(np.ptp(v, axis=0).max()) if len(v) else 0.0
    step = max(extent * tolerance, 1e-12)
    _, welded = np.unique(np.round(v / step).astype(np.int64), axis=0, return_inverse=True)
    welded = welded.reshape(-1)
    corners = welded[f]
    edges = np.concatenate([corners[:, [0, 1]], corners[:, [1, 2]]])
    vertex_label = connected_labels(int(welded.max()) + 1, edges)
    return _renumber(vertex_label[corners[:, 0]])


def _renumber(labels: np.ndarray) -> np.ndarray:
    """Labels renumbered 0..K-1 in order of first appearance."""
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))
    return order[inverse].astype(np.int64)
