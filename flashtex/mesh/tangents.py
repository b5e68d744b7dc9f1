"""Per-vertex tangent frames from UVs, shared by baking, shading and the glTF export.

Convention (glTF, the same as MikkTSpace on glTF UVs): with UVs in glTF convention (v down),
the tangent T points along +u and the bitangent B along -v (up in the image, the normal map's
green channel). glTF rebuilds ``B = cross(N, T.xyz) * T.w``; ``T.w`` is +1 or -1 (mirrored UVs).
A tangent-space normal ``(x, y, z)`` means ``x T + y B + z N``.
"""

from __future__ import annotations

import numpy as np

from ..core.checks import check_shape


def vertex_tangents(
    v_pos: np.ndarray, v_nrm: np.ndarray, v_uv: np.ndarray, t_pos_idx: np.ndarray
) -> np.ndarray:
    """Tangents with handedness, accumulated per vertex from UV derivatives of its triangles.

    Args:
        v_pos: (V, 3) float positions.
        v_nrm: (V, 3) float unit normals.
        v_uv: (V, 2) float UVs, glTF convention.
        t_pos_idx: (F, 3) int indices into all three arrays.

    Returns:
        (V, 4) float32: xyz unit, orthogonal to the normal; w in {-1, +1}. Where UVs are
        degenerate an arbitrary unit vector orthogonal to the normal is used.
    """
    check_shape("v_pos", v_pos, ("V", 3))
    check_shape("v_nrm", v_nrm, (v_pos.shape[0], 3))
    check_shape("v_uv", v_uv, (v_pos.shape[0], 2))
    check_shape("t_pos_idx", t_pos_idx, ("F", 3))
    p = v_pos[t_pos_idx].astype(np.float64)
    uv = v_uv[t_pos_idx].astype(np.float64)
    uv[..., 1] = -uv[..., 1]  # v up, so that B is the direction of increasing image "up"
    dp1, dp2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    du1, dv1 = uv[:, 1, 0] - uv[:, 0, 0], uv[:, 1, 1] - uv[:, 0, 1]
    du2, dv2 = uv[:, 2, 0] - uv[:, 0, 0], uv[:, 2, 1] - uv[:, 0, 1]
    det = du1 * dv2 - du2 * dv1
    # Dividing by det would weight triangles by inverse UV area; the sign alone keeps the
    # area weighting of the position edges, which is what a per-vertex average wants.
    s = np.sign(det)[:, None]
    t_face = (dp1 * dv2[:, None] - dp2 * dv1[:, None]) * s
    b_face = (dp2 * du1[:, None] - dp1 * du2[:, None]) * s
    t_acc = np.zeros((len(v_pos), 3))
    b_acc = np.zeros((len(v_pos), 3))
    for k in range(3):
        np.add.at(t_acc, t_pos_idx[:, k], t_face)
        np.add.at(b_acc, t_pos_idx[:, k], b_face)
    n = v_nrm.astype(np.float64)
    t = t_acc - n * (t_acc * n).sum(axis=1, keepdims=True)
    length = np.linalg.norm(t, axis=1, keepdims=True)
    fallback = _any_perpendicular(n)
    t = np.where(length > 1e-12, t / np.maximum(length, 1e-12), fallback)
    w = np.where((np.cross(n, t) * b_acc).sum(axis=1) < 0.0, -1.0, 1.0)
    return np.concatenate([t, w[:, None]], axis=1).astype(np.float32)


def _any_perpendicular(n: np.ndarray) -> np.ndarray:
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t = np.cross(n, helper)
    return t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
