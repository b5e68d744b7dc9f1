"""Polygons (OBJ and PLY faces of any corner count) cut into triangles as the file means them.

A face of n corners is triangulated by ear clipping in its own plane, so a concave polygon (an
L, a star, the 66-sided outline a CAD exporter writes) gives triangles that exactly cover it,
never the overlapping fan that cutting from its first corner gives. Triangles keep the
polygon's winding, so a face that was counter-clockwise seen from outside gives triangles that
are too.

Repeated corners (:func:`outline_corners`): a corner equal to the one before it (a closing corner
equal to the first) is dropped, and a loop written twice is read once. Any other repeat is part
of the outline: a *bridge polygon* (a keyhole), as LightWave and CAD exporters write a face with a
hole, goes in along a bridge edge, round the hole the other way, and back out along the same edge,
so the bridge's two ends each appear twice. Its full corner sequence is clipped, which covers the
face minus its hole: the area of the shoelace sum over every corner, as Blender's importers give.
A sequence whose full outline has no area (``a b a c``) falls back to its distinct corners.

Quads, the common case, are done for all faces at once: the diagonal from a reflex corner, or
from the first corner when the quad is convex. Larger polygons are clipped one at a time.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def unique_corners(corners: Sequence[int]) -> list[int]:
    """The positions in ``corners`` whose vertex index has not appeared earlier in the face.

    >>> unique_corners([1, 2, 3, 4, 1, 2, 3, 4])
    [0, 1, 2, 3]
    """
    seen: set[int] = set()
    keep = []
    for i, c in enumerate(corners):
        if c not in seen:
            seen.add(c)
            keep.append(i)
    return keep


def outline_corners(corners: Sequence[int]) -> list[int]:
    """The positions in ``corners`` that make the face's outline, in order.

    A corner equal to the one before it (cyclically: a closing corner equal to the first) is
    dropped, and a loop written k times is read once; other repeats stay (a bridge polygon's).

    >>> outline_corners([1, 2, 3, 4, 1, 2, 3, 4])
    [0, 1, 2, 3]
    >>> outline_corners([5, 5, 6, 7, 5])
    [0, 2, 3]
    >>> outline_corners([0, 4, 7, 6, 5, 4, 0, 1, 2, 3])  # a square with a hole, bridged at 0-4
    [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    """
    keep = [i for i, c in enumerate(corners) if i == 0 or c != corners[i - 1]]
    while len(keep) > 1 and corners[keep[-1]] == corners[keep[0]]:
        keep.pop()
    n = len(keep)
    for period in range(3, n // 2 + 1):
        if n % period == 0 and all(corners[keep[i]] == corners[keep[i % period]] for i in range(n)):
            return keep[:period]
    return keep


def polygon_normal(points: np.ndarray) -> np.ndarray:
    """(3,) Newell normal of a polygon: its area vector.

    Args:
        points: (n, 3) float corners in order, n >= 3.

    Returns:
        (3,) float64, pointing to the side the corners wind counter-clockwise around; its length
        is twice the area of the polygon's projection onto the plane it defines.
    """
    p = np.asarray(points, dtype=np.float64)
    return np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)


def ear_clip(points: np.ndarray) -> np.ndarray:
    """Triangulate one simple polygon by ear clipping in its best-fit plane.

    Args:
        points: (n, 3) float corners in order (n >= 3), no corner equal to the one before it.

    Returns:
        (n - 2, 3) int64 indices into ``points``, each triangle wound as the polygon. A
        self-intersecting polygon still gets n - 2 triangles (the least-bad corner is cut when no
        ear is left). A polygon with no area gives its fan. A bridge polygon (corners at one
        position twice, the outline touching itself) is clipped as the region it bounds.

    >>> square_with_notch = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [1, 1, 0], [0, 2, 0]], float)
    >>> ear_clip(square_with_notch).tolist()
    [[1, 2, 3], [0, 1, 3], [0, 3, 4]]
    """
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    normal = polygon_normal(p)
    length = np.linalg.norm(normal)
    if n == 3 or not length > 0:
        return np.stack([np.zeros(n - 2, np.int64), np.arange(1, n - 1), np.arange(2, n)], axis=1)
    normal /= length
    # A right-handed frame (u, v, normal): the polygon winds counter-clockwise in (u, v).
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    u = np.cross(helper, normal)
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    xy = np.stack([p @ u, p @ v], axis=1)
    xy = (xy - xy.mean(axis=0)) / max(float(np.abs(xy).max()), 1e-300)
    remaining = list(range(n))
    triangles = []
    while len(remaining) > 3:
        ring = np.asarray(remaining)
        a, b, c = xy[np.roll(ring, 1)], xy[ring], xy[np.roll(ring, -1)]
        turn = _cross2(b - a, c - b)  # > 0: a convex corner
        ears = np.flatnonzero(turn > 1e-14)
        best = None
        for k in ears:
            if not _any_inside(xy, ring, int(k)):
                best = int(k)
                break
        if best is None:  # no clean ear (self-intersecting or numerically flat): cut the most convex
            best = int(np.argmax(turn))
        m = len(remaining)
        triangles.append((remaining[(best - 1) % m], remaining[best], remaining[(best + 1) % m]))
        del remaining[best]
    triangles.append(tuple(remaining))
    return np.asarray(triangles, dtype=np.int64)


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _any_inside(xy: np.ndarray, ring: np.ndarray, k: int) -> bool:
    """Whether a corner of the ring other than the ear's lies inside or on the ear at ring[k]."""
    m = len(ring)
    ia, ib, ic = ring[(k - 1) % m], ring[k], ring[(k + 1) % m]
    others = np.delete(ring, [(k - 1) % m, k, (k + 1) % m])
    q = xy[others]
    # Corners at the ear's own positions (a polygon touching itself) do not block it.
    same = (q == xy[ia]).all(1) | (q == xy[ib]).all(1) | (q == xy[ic]).all(1)
    q = q[~same]
    if len(q) == 0:
        return False
    a, b, c = xy[ia], xy[ib], xy[ic]
    eps = -1e-12
    inside = (_cross2(b - a, q - a) >= eps) & (_cross2(c - b, q - b) >= eps) & (_cross2(a - c, q - c) >= eps)
    return bool(inside.any())


def triangulate_polygons(v_pos: np.ndarray, polygons: Sequence[Sequence[int]]) -> np.ndarray:
    """Cut polygon faces into triangles by ear clipping, repeated corners dropped first.

    Args:
        v_pos: (V, 3) float vertex positions the polygons index.
        polygons: F faces, each a sequence of vertex indices in winding order; an (F, 3) or
            (F, 4) array is cut in one vectorised pass.

    Returns:
        (T, 3) int64 vertex indices; faces with fewer than three distinct vertices give none.

    >>> v = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [1, 1, 0], [0, 2, 0]], float)
    >>> triangulate_polygons(v, [[0, 1, 2, 3, 4], [0, 1, 1, 0]]).shape
    (3, 3)
    """
    if isinstance(polygons, np.ndarray) and polygons.ndim == 2 and polygons.shape[1] in (3, 4):
        return _uniform(np.asarray(v_pos, dtype=np.float64), polygons.astype(np.int64))
    face, corner = triangulate_corners(v_pos, polygons)
    rows = [
        [polygons[f][c] for f, c in zip(fs, cs, strict=True)] for fs, cs in zip(face, corner, strict=True)
    ]
    return np.asarray(rows, dtype=np.int64).reshape(-1, 3)


def _uniform(v: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangles or quads given as one (F, 3|4) array, cut all at once (a scan of a million)."""
    repeated = repeats_a_vertex(faces)
    clean = faces[~repeated]
    if faces.shape[1] == 3:
        out = clean
    else:
        split = _quad_splits(v[clean])
        out = np.take_along_axis(clean[:, None, :], split, axis=2).reshape(-1, 3)
    if repeated.any():  # a corner repeated: the general path collapses it
        out = np.concatenate([out, triangulate_polygons(v, faces[repeated].tolist())])
    return out


def triangulate_corners(
    v_pos: np.ndarray, polygons: Sequence[Sequence[int]]
) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate faces and say which face and corner each triangle corner came from.

    Args:
        v_pos: (V, 3) float vertex positions the polygons index.
        polygons: F faces, each a sequence of vertex indices in winding order.

    Returns:
        ``(face, corner)``, both (T, 3) int64: triangle t's j-th corner is corner
        ``corner[t, j]`` of face ``face[t, 0]`` (a face's triangles repeat its index on all three
        columns). So the vertex is ``polygons[face[t, j]][corner[t, j]]``, and per-corner data of
        a format (OBJ's ``v/vt/vn`` tokens) follows the same lookup. Faces with fewer than three
        distinct vertices give no triangle.
    """
    v = np.asarray(v_pos, dtype=np.float64)
    faces, corners = [], []
    quads: list[tuple[int, list[int]]] = []
    for f, poly in enumerate(polygons):
        keep = _face_corners(v, poly)
        if len(keep) < 3:
            continue
        if len(keep) == 3:
            faces.append([f, f, f])
            corners.append(keep)
        elif len(keep) == 4:
            quads.append((f, keep))
        else:
            local = ear_clip(v[[poly[i] for i in keep]])
            kept = np.asarray(keep)
            faces.extend([[f, f, f]] * len(local))
            corners.extend(kept[local].tolist())
    if quads:
        qf = np.asarray([f for f, _ in quads], dtype=np.int64)
        qc = np.asarray([k for _, k in quads], dtype=np.int64)
        qv = np.asarray([[polygons[f][i] for i in k] for f, k in quads], dtype=np.int64)
        split = _quad_splits(v[qv])
        faces.extend(np.repeat(qf, 2)[:, None].repeat(3, 1).tolist())
        corners.extend(np.take_along_axis(qc[:, None, :], split, axis=2).reshape(-1, 3).tolist())
    if not faces:
        return np.zeros((0, 3), np.int64), np.zeros((0, 3), np.int64)
    return np.asarray(faces, dtype=np.int64), np.asarray(corners, dtype=np.int64)


def _face_corners(v: np.ndarray, poly: Sequence[int]) -> list[int]:
    """The corners a face is clipped with: its outline, or its distinct corners when the outline
    repeats a vertex and bounds no area (a degenerate ``a b a c``)."""
    keep = outline_corners(poly)
    vertices = [poly[i] for i in keep]
    if len(set(vertices)) == len(vertices):
        return keep
    p = v[vertices]
    extent = float(np.ptp(p, axis=0).max())
    if np.linalg.norm(polygon_normal(p)) > 1e-9 * extent * extent:
        return keep
    return unique_corners(poly)


def repeats_a_vertex(faces: np.ndarray) -> np.ndarray:
    """(F,) bool: rows of an (F, n) index array that name one vertex twice.

    >>> repeats_a_vertex(np.array([[0, 1, 2, 3], [0, 1, 1, 2]])).tolist()
    [False, True]
    """
    n = faces.shape[1]
    repeated = np.zeros(len(faces), bool)
    for a in range(n):
        for b in range(a + 1, n):
            repeated |= faces[:, a] == faces[:, b]
    return repeated


def cut_from_1_to_3(q: np.ndarray) -> np.ndarray:
    """(Q,) bool: quads whose right cut is the diagonal 1-3, not the fan's 0-2.

    A concave quad has one reflex corner, and only the diagonal from it stays inside: 1-3 when
    corner 1 or 3 is reflex (turning against the quad's Newell normal), else 0-2.

    Args:
        q: (Q, 4, 3) float corner positions in winding order.
    """
    normal = np.cross(q, np.roll(q, -1, axis=1)).sum(axis=1)
    edge_in = q - np.roll(q, 1, axis=1)
    edge_out = np.roll(q, -1, axis=1) - q
    turn = np.einsum("qkc,qc->qk", np.cross(edge_in, edge_out), normal)
    return (turn[:, 1] < 0) | (turn[:, 3] < 0)


def _quad_splits(q: np.ndarray) -> np.ndarray:
    """(Q, 2, 3) corner positions (0..3) of the two triangles of each (Q, 4, 3) quad
    (:func:`cut_from_1_to_3`; convex quads as a fan would cut them)."""
    split = np.where(
        cut_from_1_to_3(q)[:, None, None],
        np.array([[0, 1, 3], [1, 2, 3]]),
        np.array([[0, 1, 2], [0, 2, 3]]),
    )
    return split.reshape(-1, 2, 3)
