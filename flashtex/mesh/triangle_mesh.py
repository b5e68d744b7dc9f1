"""The triangle mesh type every layer above passes around, and the error a bad mesh file raises.

Conventions (used everywhere in :mod:`flashtex`):

* Space is right-handed with +Y up and +Z towards the front (glTF). A mesh is normalised so its
  bounding box is centred on the origin and its largest absolute coordinate is 1
  (:func:`flashtex.mesh.normalize.normalize_mesh`).
* UVs use the glTF convention: origin at the top-left of the image, ``u`` to the right, ``v``
  down.
* Arrays are numpy: ``v_*`` per vertex, ``t_*_idx`` per triangle (the nvdiffrec naming).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..core.checks import check_shape


class MeshError(ValueError):
    """A mesh file that cannot be used, with a message that says why and what to do."""


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh in normalised space.

    Attributes:
        v_pos: (V, 3) float32 vertex positions, normalised (max |coord| = 1, centred bbox).
        t_pos_idx: (F, 3) int64 vertex indices per triangle, counter-clockwise seen from outside.
        v_uv: (V, 2) float32 UVs in [0, 1], glTF convention (origin top-left), or None.
        to_world: (4, 4) float64 affine transform from normalised space to the file's units and
            placement in glTF axes (+Y up).
        name: a label for messages and file names.
        v_color: (V, 3) float32 linear vertex colours in [0, 1] from the file, or None.
        texture: (H, W, 3) float32 linear base-colour texture from the file (indexed by
            ``v_uv``), or None.
        roughness_metallic: (H', W', 2) float32 roughness and metallic in [0, 1] from the file's
            glTF metallic-roughness texture (channels G and B, times the material's factors), or
            None; normal_map: (H'', W'', 3) float32 unit tangent-space normals from its normal
            texture (OpenGL, green up), or None. Both only with ``texture``.
        v_nrm: (V, 3) float32 unit vertex normals in normalised space (the file's, or split at
            creases by :func:`load_mesh`), or None: then :func:`mesh_normals` computes smooth ones.
        uv_source: where ``v_uv`` came from, in words for a log line (``"the file's TEXCOORD_1"``,
            ``"a new xatlas layout"``), or why there are none.
    """

    v_pos: np.ndarray
    t_pos_idx: np.ndarray
    v_uv: np.ndarray | None = None
    to_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    name: str = "mesh"
    v_color: np.ndarray | None = None
    texture: np.ndarray | None = None
    roughness_metallic: np.ndarray | None = None
    normal_map: np.ndarray | None = None
    v_nrm: np.ndarray | None = None
    uv_source: str = ""

    def __post_init__(self) -> None:
        check_shape("v_pos", self.v_pos, ("V", 3))
        check_shape("t_pos_idx", self.t_pos_idx, ("F", 3))
        if self.v_uv is not None:
            check_shape("v_uv", self.v_uv, (self.v_pos.shape[0], 2))
        if self.v_color is not None:
            check_shape("v_color", self.v_color, (self.v_pos.shape[0], 3))
        if self.v_nrm is not None:
            check_shape("v_nrm", self.v_nrm, (self.v_pos.shape[0], 3))
        check_shape("to_world", self.to_world, (4, 4))

    @property
    def num_vertices(self) -> int:
        return int(self.v_pos.shape[0])

    @property
    def num_faces(self) -> int:
        return int(self.t_pos_idx.shape[0])

    def with_uv(
        self,
        v_pos: np.ndarray,
        t_pos_idx: np.ndarray,
        v_uv: np.ndarray,
        vmapping: np.ndarray | None = None,
        uv_source: str = "a new xatlas layout",
    ) -> Mesh:
        """Return a copy with new (seam-split) vertices and UVs, keeping ``to_world`` and name.

        ``vmapping`` (V',) gives the old vertex of each new one, to carry vertex colours and
        normals over (without it both are dropped); the file's texture belongs to the old UVs and
        is dropped.
        """
        color = self.v_color[vmapping] if self.v_color is not None and vmapping is not None else None
        nrm = self.v_nrm[vmapping] if self.v_nrm is not None and vmapping is not None else None
        return replace(
            self,
            v_pos=v_pos,
            t_pos_idx=t_pos_idx,
            v_uv=v_uv,
            v_color=color,
            v_nrm=nrm,
            uv_source=uv_source,
            texture=None,
            roughness_metallic=None,
            normal_map=None,
        )
