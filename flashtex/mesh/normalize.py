"""Normalised mesh space: the file's up axis turned to +Y, the bounding box centred, max |coord| = 1.

``Mesh.to_world`` (the second result of :func:`normalize_mesh`) is the (4, 4) affine matrix
(uniform scale + translation) from normalised space back to the file's units and placement, in
glTF axes (+Y up). For a +Y-up file these are exactly the file's coordinates; a file declared +Z
up is exported standing upright in glTF viewers, and Blender's glTF importer turns it back to +Z
up, where it started.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.checks import check_choice, check_shape
from .triangle_mesh import MeshError

UP_AXES = ("+Y", "+Z", "-Y", "-Z", "+X", "-X")


def up_axis_rotation(up_axis: str) -> np.ndarray:
    """(3, 3) rotation taking a file whose up axis is ``up_axis`` to +Y up.

    ``"+Z"`` is Blender/CAD style (front = -Y), mapped as Blender's glTF exporter does:
    (x, y, z) -> (x, z, -y).
    """
    check_choice("up_axis", up_axis, UP_AXES)
    rotations = {
        "+Y": np.eye(3),
        "-Y": np.diag([1.0, -1.0, -1.0]),
        "+Z": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]),
        "-Z": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),
        "+X": np.array([[0, -1.0, 0], [1.0, 0, 0], [0, 0, 1.0]]),
        "-X": np.array([[0, 1.0, 0], [-1.0, 0, 0], [0, 0, 1.0]]),
    }
    return rotations[up_axis]


def normalize_mesh(v_pos: np.ndarray, up_axis: str = "+Y") -> tuple[np.ndarray, np.ndarray]:
    """Rotate to +Y up, centre the bounding box and scale so max |coord| = 1.

    Args:
        v_pos: (V, 3) float vertex positions in file space, finite, not all equal.
        up_axis: the file's up axis, one of :data:`UP_AXES`.

    Returns:
        (V, 3) float32 normalised positions and the (4, 4) float64 ``to_world`` matrix
        (scale and translation only: the up-axis rotation is kept, so the result is +Y up).

    Example:
        A +Z-up box 4 units tall standing on the ground comes out +Y up, centred, at most 1:

        >>> box = np.array([[0, 0, 0], [2, 1, 4], [2, 0, 0], [0, 1, 4]], dtype=np.float64)
        >>> v, to_world = normalize_mesh(box, "+Z")
        >>> v.min(0).tolist(), v.max(0).tolist()
        ([-0.5, -1.0, -0.25], [0.5, 1.0, 0.25])
        >>> np.diag(to_world).tolist()
        [2.0, 2.0, 2.0, 1.0]

    Raises:
        MeshError: if the mesh has zero extent.
    """
    check_shape("v_pos", v_pos, ("V", 3))
    rot = up_axis_rotation(up_axis)
    p = v_pos.astype(np.float64) @ rot.T
    centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
    extent = float(np.abs(p - centre).max())
    if not extent > 0.0 or not math.isfinite(extent):
        raise MeshError("the mesh has zero size (all vertices at one point)")
    to_world = np.eye(4)
    to_world[:3, :3] *= extent
    to_world[:3, 3] = centre
    return ((p - centre) / extent).astype(np.float32), to_world
