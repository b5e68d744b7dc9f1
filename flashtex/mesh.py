"""Triangle meshes: loading from disk, normalisation and vertex attributes.

Conventions (used everywhere in :mod:`flashtex`):

* Space is right-handed with +Y up and +Z towards the front (glTF). A mesh is normalised so its
  bounding box is centred on the origin and its largest absolute coordinate is 1.
* ``Mesh.to_world`` is the (4, 4) affine matrix (uniform scale + translation) from normalised
  space back to the file's units and placement, in glTF axes (+Y up). For a +Y-up file these are
  exactly the file's coordinates; a file declared +Z up is exported standing upright in glTF
  viewers, and Blender's glTF importer turns it back to +Z up, where it started.
* UVs use the glTF convention: origin at the top-left of the image, ``u`` to the right, ``v``
  down. OBJ/PLY-style UVs (origin bottom-left) are flipped on load.
* Arrays are numpy: ``v_*`` per vertex, ``t_*_idx`` per triangle (the nvdiffrec naming).
* Normals: a loaded mesh carries ``v_nrm``, the file's vertex normals when it has them, else
  normals split at creases (:func:`crease_normals`), so a hard edge is a pair of vertices with one
  position and two normals. Welding never merges such a pair. :func:`mesh_normals` is what
  renderer, tangents and export use: ``v_nrm``, or smooth :func:`vertex_normals` without it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace

import numpy as np

from .checks import check_choice, check_range, check_shape
from .color import srgb_to_linear
from .mesh_header import MESH_EXTENSIONS, count_faces

UP_AXES = ("+Y", "+Z", "-Y", "-Z", "+X", "-X")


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
        self, v_pos: np.ndarray, t_pos_idx: np.ndarray, v_uv: np.ndarray, vmapping: np.ndarray | None = None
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
            texture=None,
            roughness_metallic=None,
            normal_map=None,
        )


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


def _read_geometries(path: str) -> list[tuple[object, np.ndarray | None]]:
    """Every geometry instance moved to its node's place, with the file's normals (or None)."""
    import trimesh

    try:
        scene = trimesh.load(path, force="scene", process=False)
    except Exception as exc:  # trimesh raises many types for broken files
        raise MeshError(
            f"could not read {os.path.basename(path)!r} as a mesh ({type(exc).__name__}: {exc}); "
            "the file may be truncated or not a mesh: re-export it as GLB, OBJ, PLY or STL"
        ) from exc
    # As Scene.dump(), which flattens the scene graph, but reading the file's normals first: a
    # copy loses them, and trimesh would compute smooth ones on request.
    out = []
    for node in scene.graph.nodes_geometry:
        transform, geometry_name = scene.graph[node]
        source = scene.geometry[geometry_name]
        normals = _file_normals(source, transform) if isinstance(source, trimesh.Trimesh) else None
        current = source.copy()
        if hasattr(current, "to_3D"):  # a 2D path: not a surface, only reported
            out.append((current, None))
            continue
        current.apply_transform(transform)
        out.append((current, normals))
    return out


def _file_normals(g, transform: np.ndarray) -> np.ndarray | None:
    """(V, 3) float64 unit vertex normals the file gave ``g``, moved by ``transform``, or None.

    trimesh's loaders (glTF NORMAL, OBJ ``vn``, PLY ``nx ny nz``) hand the normals to the
    constructor, which keeps them in the cache; without them trimesh would compute smooth ones
    on request, so only the cache says whether the file had any. Normals move with the
    inverse transpose of the transform's linear part. Non-finite or zero normals: None.
    """
    cache = getattr(g, "_cache", None)
    try:
        given = cache is not None and "vertex_normals" in cache
    except Exception:  # a trimesh whose cache works differently: no file normals
        given = False
    if not given:
        return None
    n = np.asarray(g.vertex_normals, dtype=np.float64)
    linear = np.asarray(transform, dtype=np.float64)[:3, :3]
    if n.shape != (len(g.vertices), 3) or not abs(np.linalg.det(linear)) > 1e-30:
        return None
    n = n @ np.linalg.inv(linear)  # rows: (L^-T n)^T
    length = np.linalg.norm(n, axis=1, keepdims=True)
    if not (np.isfinite(n).all() and (length > 1e-6).all()):
        return None
    return n / length


def _too_many_faces(path: str, num_faces: int, max_faces: int) -> MeshError:
    return MeshError(
        f"{os.path.basename(path)!r} has {num_faces} triangles, over the limit of {max_faces}; "
        "decimate the mesh or raise max_faces"
    )


def load_mesh(
    path: str | os.PathLike,
    up_axis: str = "+Y",
    max_faces: int = 2_000_000,
    crease_angle_deg: float = 30.0,
) -> Mesh:
    """Load a GLB, glTF, OBJ, PLY or STL file as one normalised triangle mesh.

    Scenes are flattened with their node transforms; polygons are triangulated; vertices are
    welded by position (and UV, when every part has UVs, which are then kept; and normal).

    Normals (``Mesh.v_nrm``): when every part has vertex normals in the file (glTF ``NORMAL``,
    OBJ ``vn``, PLY ``nx ny nz``; finite, non-zero), those, moved with the node transforms
    (inverse transpose) and the up-axis rotation, renormalised. Otherwise vertices are split at
    creases sharper than ``crease_angle_deg`` (:func:`crease_normals`), so hard edges stay hard.

    Args:
        path: the mesh file.
        up_axis: which axis is up in the file (+Y for glTF, often +Z for STL/OBJ from CAD).
        max_faces: refuse meshes with more triangles than this.
        crease_angle_deg: in [0, 180], for files without normals: edges whose triangles' normals
            differ by more than this are shaded hard; 180 smooths everywhere.

    Returns:
        The normalised :class:`Mesh`; ``to_world`` maps it back to the file's units (+Y up).

    Raises:
        MeshError: unknown extension, unreadable file, no faces, NaN/inf coordinates, or more
            than ``max_faces`` triangles.
        ValueError: ``crease_angle_deg`` outside [0, 180].
    """
    import trimesh

    check_range("crease_angle_deg", crease_angle_deg, 0.0, 180.0)
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in MESH_EXTENSIONS:
        raise MeshError(f"unsupported file type {ext!r}; use one of {', '.join(MESH_EXTENSIONS)}")
    if not os.path.isfile(path):
        raise MeshError(f"file not found: {os.path.basename(path)!r}")
    declared = count_faces(path)
    if declared is not None and declared > max_faces:  # refused before parsing it
        raise _too_many_faces(path, declared, max_faces)
    geometries = _read_geometries(path)
    found = [(g, n) for g, n in geometries if isinstance(g, trimesh.Trimesh) and len(g.faces) > 0]
    parts = [g for g, _ in found]
    if not parts:
        kinds = sorted({type(g).__name__ for g, _ in geometries}) or ["nothing"]
        raise MeshError(
            f"{os.path.basename(path)!r} has no triangle faces (found {', '.join(kinds)}); "
            "a point cloud or line set cannot be textured: export a surface mesh"
        )
    num_faces = sum(len(g.faces) for g in parts)
    if num_faces > max_faces:
        raise _too_many_faces(path, num_faces, max_faces)
    uvs = [_part_uv(g) for g in parts]
    keep_uv = all(uv is not None for uv in uvs)
    colors = [_part_vertex_colors(g) for g in parts]
    keep_color = all(c is not None for c in colors)
    textures = {id(t): t for t in (_part_texture(g) for g in parts) if t is not None}
    keep_nrm = all(n is not None for _, n in found)
    v_list, f_list, uv_list, offset = [], [], [], 0
    for g, uv in zip(parts, uvs, strict=True):
        v_list.append(np.asarray(g.vertices, dtype=np.float64))
        f_list.append(np.asarray(g.faces, dtype=np.int64) + offset)
        if keep_uv:
            uv_list.append(uv)
        offset += len(g.vertices)
    v_pos = np.concatenate(v_list)
    t_pos_idx = np.concatenate(f_list)
    if not np.isfinite(v_pos).all():
        raise MeshError(
            f"{os.path.basename(path)!r} has NaN or infinite vertex coordinates; "
            "repair the mesh in your 3D tool and export it again"
        )
    v_uv = np.concatenate(uv_list) if keep_uv else None
    v_color = np.concatenate(colors) if keep_color else None
    v_nrm = np.concatenate([n for _, n in found]) if keep_nrm else None
    keep, t_pos_idx = weld_indices(v_pos, t_pos_idx, v_uv, v_nrm)
    v_pos = v_pos[keep]
    v_uv = v_uv[keep] if v_uv is not None else None
    v_color = v_color[keep].astype(np.float32) if v_color is not None else None
    v_nrm = v_nrm[keep] if v_nrm is not None else None
    # The textures of a single-part mesh (the common case) are kept: to initialise a texture field,
    # or to relight / re-export an existing result.
    single = keep_uv and len(textures) == 1 and len(parts) == 1
    texture = next(iter(textures.values())) if single else None
    rm, normal_map = _part_pbr_maps(parts[0]) if single else (None, None)
    t_pos_idx = _drop_degenerate(v_pos, t_pos_idx)
    if len(t_pos_idx) == 0:
        raise MeshError(f"{os.path.basename(path)!r} has only zero-area triangles")
    v_norm, to_world = normalize_mesh(v_pos, up_axis)
    if v_nrm is not None:
        # Normalising scales uniformly and translates: only the up-axis rotation turns normals.
        v_nrm = v_nrm @ up_axis_rotation(up_axis).T
        v_nrm = (v_nrm / np.linalg.norm(v_nrm, axis=1, keepdims=True)).astype(np.float32)
    else:
        vmapping, t_pos_idx, v_nrm = crease_normals(v_norm, t_pos_idx, crease_angle_deg)
        v_norm = v_norm[vmapping]
        v_uv = v_uv[vmapping] if v_uv is not None else None
        v_color = v_color[vmapping] if v_color is not None else None
    name = os.path.splitext(os.path.basename(path))[0]
    return Mesh(v_norm, t_pos_idx, v_uv, to_world, name, v_color, texture, rm, normal_map, v_nrm)


def _part_uv(g) -> np.ndarray | None:
    """UVs of a trimesh part in glTF convention, or None when absent or unusable."""
    uv = getattr(g.visual, "uv", None)
    if uv is None or len(uv) != len(g.vertices):
        return None
    uv = np.asarray(uv, dtype=np.float64)
    if not np.isfinite(uv).all():
        return None
    # trimesh stores UVs with the origin at the bottom-left, for every format.
    return np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1)


def _srgb8_to_linear(x: np.ndarray) -> np.ndarray:
    return srgb_to_linear(np.asarray(x, dtype=np.float64) / 255.0)


def _part_vertex_colors(g) -> np.ndarray | None:
    """(V, 3) linear vertex colours of a part, or None (file colours are 8-bit sRGB)."""
    if getattr(g.visual, "kind", None) != "vertex":
        return None
    colors = np.asarray(g.visual.vertex_colors)
    if colors.shape != (len(g.vertices), 4):
        return None
    return _srgb8_to_linear(colors[:, :3])


def _part_texture(g) -> np.ndarray | None:
    """(H, W, 3) float32 linear base-colour texture of a part, or None."""
    material = getattr(g.visual, "material", None)
    image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
    rgb = None if image is None else _rgb(image)
    return None if rgb is None else srgb_to_linear(rgb).astype(np.float32)


def _rgb(image) -> np.ndarray | None:
    """(H, W, 3) float64 in [0, 1] of a PIL image (8-bit values / 255), or None if unreadable."""
    try:
        return np.asarray(image.convert("RGB"), dtype=np.float64) / 255.0
    except (AttributeError, OSError, ValueError):
        return None


def _part_pbr_maps(g) -> tuple[np.ndarray | None, np.ndarray | None]:
    """A glTF part's (H, W, 2) roughness-metallic and (H, W, 3) unit normal maps, or None each."""
    material = getattr(g.visual, "material", None)
    rm = normal = None
    mr_image = getattr(material, "metallicRoughnessTexture", None)
    if mr_image is not None and (mr := _rgb(mr_image)) is not None:
        rough = getattr(material, "roughnessFactor", None)
        metal = getattr(material, "metallicFactor", None)
        rough, metal = (1.0 if rough is None else rough), (1.0 if metal is None else metal)  # glTF defaults
        rm = np.stack([mr[..., 1] * rough, mr[..., 2] * metal], -1).clip(0.0, 1.0).astype(np.float32)
    n_image = getattr(material, "normalTexture", None)
    if n_image is not None and (n := _rgb(n_image)) is not None:
        n = 2.0 * n - 1.0
        normal = (n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-6)).astype(np.float32)
    return rm, normal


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
    """
    keep, t_new = weld_indices(v_pos, t_pos_idx, v_uv, v_nrm)
    return v_pos[keep], t_new, None if v_uv is None else v_uv[keep], None if v_nrm is None else v_nrm[keep]


def _drop_degenerate(v_pos: np.ndarray, t_pos_idx: np.ndarray) -> np.ndarray:
    t = t_pos_idx
    distinct = (t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])
    tri = v_pos[t]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return t[distinct & (area2 > 0.0)]
