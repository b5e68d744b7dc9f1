"""Reading mesh files (GLB, glTF, OBJ, PLY, STL) into a normalised :class:`~flashtex.mesh.triangle_mesh.Mesh`.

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

import io
import os

import numpy as np

from ..core.checks import check_range
from ..core.color import srgb_to_linear
from .gltf_plain import plain_glb
from .header import MESH_EXTENSIONS, count_faces
from .normalize import normalize_mesh, up_axis_rotation
from .normals import crease_normals
from .obj_polygons import bad_face_line, triangulate_obj_text
from .ply import read_ply
from .polygons import triangulate_polygons
from .triangle_mesh import Mesh, MeshError
from .weld import weld_indices


def _open_scene(path: str, uv_notes: list[str]):
    """The file as a trimesh Scene: glTF rewritten plain (``uv_notes`` gets where its UVs come
    from, :func:`plain_glb`), OBJ polygons ear-clipped first."""
    import trimesh

    ext = os.path.splitext(path)[1].lower()
    if ext in (".glb", ".gltf"):  # errors in the file are named by plain_glb itself
        data = plain_glb(path, uv_notes)
        return trimesh.load(io.BytesIO(data), file_type="glb", force="scene", process=False)
    if ext == ".obj":
        with open(path, "rb") as f:
            text = trimesh.util.decode_text(f.read())
        clipped = triangulate_obj_text(text)
        try:
            if clipped is None:
                return trimesh.load(path, force="scene", process=False)
            resolver = trimesh.resolvers.FilePathResolver(path)
            data = io.BytesIO(clipped.encode("utf-8"))
            return trimesh.load(data, file_type="obj", resolver=resolver, force="scene", process=False)
        except Exception as exc:  # trimesh's words for a broken face: say which line instead
            if (why := bad_face_line(text)) is not None:
                raise MeshError(
                    f"{os.path.basename(path)!r} is not a valid OBJ file: {why}; export it again"
                ) from exc
            raise
    if ext == ".stl":
        _check_stl_length(path)
    if ext == ".ply":
        return _ply_scene(path)
    return trimesh.load(path, force="scene", process=False)


def _read_geometries(path: str, uv_notes: list[str]) -> list[tuple[object, np.ndarray | None]]:
    """Every geometry instance moved to its node's place, with the file's normals (or None)."""
    import trimesh

    try:
        scene = _open_scene(path, uv_notes)
    except MeshError:
        raise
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
        # trimesh reverses the winding under a mirroring transform, so faces still face out.
        current.apply_transform(transform)
        out.append((current, normals))
    return out


def _check_stl_length(path: str) -> None:
    """Refuse a binary STL shorter than the triangles its header declares (a cut download)."""
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        head = f.read(1024)
    if len(head) < 84 or head.lstrip()[:5].lower() == b"solid" and b"facet" in head:
        return  # too short to say (the reader reports it), or ASCII STL
    declared = int.from_bytes(head[80:84], "little")
    if 84 + 50 * declared > size:
        raise MeshError(
            f"{os.path.basename(path)!r} is truncated or not an STL file: its header declares "
            f"{declared} triangles ({84 + 50 * declared} bytes), the file has {size}; export it again"
        )


def _ply_scene(path: str):
    """A PLY file as a trimesh Scene, its polygon faces ear-clipped (trimesh would fan them)."""
    import trimesh

    ply = read_ply(path)
    v = ply.positions
    if isinstance(ply.faces, np.ndarray):  # every face the same size
        wrong = np.flatnonzero(((ply.faces < 0) | (ply.faces >= len(v))).any(axis=1))
        bad = int(wrong[0]) if len(wrong) else None
        polygonal = ply.faces.shape[1] > 3
    else:
        bad = next(
            (i for i, f in enumerate(ply.faces) if len(f) and (f.min() < 0 or f.max() >= len(v))), None
        )
        polygonal = any(len(f) > 3 for f in ply.faces)
    if bad is not None:
        raise MeshError(
            f"{os.path.basename(path)!r}: face {bad} uses a vertex index outside 0..{len(v) - 1}; "
            "the file is damaged: export it again"
        )
    if not polygonal:
        return trimesh.load(path, force="scene", process=False)
    kwargs = {}
    if all(k in ply.vertex for k in ("nx", "ny", "nz")):
        kwargs["vertex_normals"] = np.stack([ply.vertex[k] for k in ("nx", "ny", "nz")], axis=1)
    loaded = None
    if any(c.startswith("TextureFile") for c in ply.comments):
        try:  # trimesh's texture image, where it reads the file and keeps its vertices
            loaded = trimesh.load(path, force="mesh", process=False)
        except Exception:  # it cannot read binary PLY with mixed polygon sizes: no image then
            loaded = None
    if loaded is not None and len(loaded.vertices) == len(v) and loaded.visual.kind in ("texture", "vertex"):
        kwargs["visual"] = loaded.visual
    else:
        if all(k in ply.vertex for k in ("red", "green", "blue")):
            kwargs["vertex_colors"] = np.stack([ply.vertex[k] for k in ("red", "green", "blue")], axis=1)
        names = next(
            (
                n
                for n in (("s", "t"), ("u", "v"), ("texture_u", "texture_v"))
                if all(k in ply.vertex for k in n)
            ),
            None,
        )
        if names is not None:  # bottom-left origin, as trimesh keeps UVs
            uv = np.stack([ply.vertex[k].astype(np.float64) for k in names], axis=1)
            kwargs["visual"] = trimesh.visual.TextureVisuals(uv=uv)
    faces = triangulate_polygons(v, ply.faces)
    return trimesh.Scene(trimesh.Trimesh(v, faces, process=False, **kwargs))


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

    Scenes are flattened with their node transforms (a mirroring one reverses the winding);
    glTF is read through :func:`~flashtex.mesh.gltf_plain.plain_glb` (Draco, meshopt, quantized
    attributes, strips, fans, instancing); OBJ and PLY polygons are ear-clipped in their plane
    (:mod:`flashtex.mesh.polygons`); vertices are welded by position (and UV, when every part has
    UVs, which are then kept; and normal). A glTF primitive's UVs are the set its material reads,
    ``KHR_texture_transform`` applied (:mod:`flashtex.mesh.gltf_uv`). ``Mesh.uv_source`` says
    which UVs were kept, or why none were (a file where only some parts have UVs is unwrapped
    whole). See ``docs/mesh_files.md``.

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
        MeshError: unknown extension, unreadable or malformed file (the message names the
            cause and where: a JSON path, an OBJ line, a PLY face), glTF 1.0, a compression
            whose decoder is missing, no faces, NaN/inf coordinates, or more than
            ``max_faces`` triangles.
        ValueError: ``crease_angle_deg`` outside [0, 180].
    """
    import trimesh

    check_range("crease_angle_deg", crease_angle_deg, 0.0, 180.0)
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".zip":
        raise MeshError(
            f"{os.path.basename(path)!r} is a zip: upload it with LoadMesh's upload button (or the "
            "client), which unpacks it into a folder of input/3d, and choose the mesh inside it"
        )
    if ext not in MESH_EXTENSIONS:
        raise MeshError(f"unsupported file type {ext!r}; use one of {', '.join(MESH_EXTENSIONS)}")
    if not os.path.isfile(path):
        raise MeshError(f"file not found: {os.path.basename(path)!r}")
    declared = count_faces(path)
    if declared is not None and declared > max_faces:  # refused before parsing it
        raise _too_many_faces(path, declared, max_faces)
    uv_notes: list[str] = []
    geometries = _read_geometries(path, uv_notes)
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
    with_uv = sum(uv is not None for uv in uvs)
    keep_uv = with_uv == len(parts)
    uv_source = _uv_source(ext, with_uv, len(parts), uv_notes)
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
    return Mesh(v_norm, t_pos_idx, v_uv, to_world, name, v_color, texture, rm, normal_map, v_nrm, uv_source)


def _uv_source(ext: str, with_uv: int, parts: int, notes: list[str]) -> str:
    """:attr:`Mesh.uv_source` of a loaded file: the set kept, or why none is."""
    if with_uv == 0:
        return "none in the file"
    if with_uv < parts:
        return (
            f"none kept: {with_uv} of {parts} parts have UVs in the file, so the whole mesh is "
            "unwrapped anew (BakeUV, SDSOptimize) and no part keeps its own layout"
        )
    if notes:
        return "the file's " + " and ".join(sorted(set(notes))) + ", as its materials' textures read them"
    return "the file's " + {".glb": "TEXCOORD_0", ".gltf": "TEXCOORD_0", ".obj": "vt coordinates"}.get(
        ext, "UVs"
    )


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


def _drop_degenerate(v_pos: np.ndarray, t_pos_idx: np.ndarray) -> np.ndarray:
    t = t_pos_idx
    distinct = (t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])
    tri = v_pos[t]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return t[distinct & (area2 > 0.0)]
