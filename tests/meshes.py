"""Small test meshes and mesh files, built by the tests themselves."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh


def box_with_uv() -> trimesh.Trimesh:
    """A 2 x 1 x 0.5 box offset from the origin, one UV quad per side laid out in a 3 x 2 grid."""
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    verts, faces, uvs = [], [], []
    for k, q in enumerate(quads):
        cu, cv = (k % 3) / 3.0, (k // 3) / 2.0
        quad_uv = [(0.02, 0.02), (0.31, 0.02), (0.31, 0.48), (0.02, 0.48)]
        base = len(verts)
        for c, (u, v) in zip(q, quad_uv, strict=True):
            verts.append(corners[c] * [2.0, 1.0, 0.5] + [3.0, -1.0, 2.0])
            uvs.append((cu + u, cv + v))
        faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    mesh = trimesh.Trimesh(np.array(verts), np.array(faces), process=False)
    mesh.fix_normals()
    mesh.visual = trimesh.visual.TextureVisuals(uv=np.array(uvs))
    return mesh


def write_painted_box(path: Path) -> Path:
    """The UV box with a base-colour texture: the left half of the image red, the right half blue."""
    from PIL import Image

    src = box_with_uv()
    image = np.zeros((64, 64, 3), np.uint8)
    image[:, :32], image[:, 32:] = (200, 40, 40), (40, 40, 200)
    material = trimesh.visual.material.PBRMaterial(baseColorTexture=Image.fromarray(image))
    src.visual = trimesh.visual.TextureVisuals(uv=src.visual.uv, material=material)
    src.export(path)
    return path


def write_obj_quads(path: Path) -> Path:
    """Two quads in an OBJ with UVs (vt) and a polygon of 5 sides: tests triangulation."""
    path.write_text(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\nv 3 0.5 0\n"
        "vt 0 0\nvt 0.5 0\nvt 0.5 1\nvt 0 1\nvt 1 0\nvt 1 1\nvt 1 0.5\n"
        "f 1/1 2/2 3/3 4/4\nf 2/2 5/5 6/6 3/3\nf 5/5 7/7 6/6\n"
    )
    return path


def write_point_cloud(path: Path) -> Path:
    trimesh.PointCloud(np.random.default_rng(0).normal(size=(50, 3))).export(path)
    return path


def write_nan_obj(path: Path) -> Path:
    path.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    return path


def write_truncated_glb(path: Path, source: trimesh.Trimesh) -> Path:
    data = source.export(file_type="glb")
    path.write_bytes(data[: len(data) // 2])
    return path


def write_garbage(path: Path) -> Path:
    path.write_bytes(b"this is not a mesh at all\x00\x01\x02" * 10)
    return path


def two_part_scene() -> trimesh.Scene:
    """Two unit boxes under different node transforms (one translated, one scaled)."""
    scene = trimesh.Scene()
    scene.add_geometry(
        trimesh.creation.box((1, 1, 1)),
        node_name="a",
        transform=trimesh.transformations.translation_matrix([5, 0, 0]),
    )
    scale = np.diag([2.0, 2.0, 2.0, 1.0])
    scene.add_geometry(trimesh.creation.box((1, 1, 1)), node_name="b", transform=scale)
    return scene


def hard_cube() -> trimesh.Trimesh:
    """The UV box (24 vertices, 4 per side) with per-face vertex normals: every edge hard."""
    src = box_with_uv()
    normals = np.repeat(src.face_normals[::2], 4, axis=0)  # two triangles per side, in order
    return trimesh.Trimesh(src.vertices, src.faces, vertex_normals=normals, visual=src.visual, process=False)


def hard_cylinder(sections: int = 8) -> trimesh.Trimesh:
    """A Y-axis cylinder (radius 1, y in [-1, 1]) with smooth radial side normals and flat caps.

    With 8 sections the side's faces meet at 45 degrees: a crease split at 30 degrees would make
    them faceted, so only the file's normals give the smooth side. UVs: the side in the top half
    (seam copies at u = 0 and u = 1), the caps as discs in the bottom half.
    """
    angle = np.linspace(0.0, 2.0 * np.pi, sections + 1)
    cos, sin = np.cos(angle), np.sin(angle)
    verts, normals, uvs, faces = [], [], [], []
    for y, v in ((-1.0, 0.48), (1.0, 0.02)):  # side rings, seam vertex repeated
        for k in range(sections + 1):
            verts.append((cos[k], y, sin[k]))
            normals.append((cos[k], 0.0, sin[k]))
            uvs.append((0.01 + 0.98 * k / sections, v))
    ring = sections + 1
    for k in range(sections):
        a, b, c, d = k, k + 1, ring + k + 1, ring + k
        faces += [(a, b, c), (a, c, d)]
    for y, cu in ((-1.0, 0.25), (1.0, 0.75)):  # caps: centre, then rim
        centre = len(verts)
        verts.append((0.0, y, 0.0))
        normals.append((0.0, y, 0.0))
        uvs.append((cu, 0.75))
        for k in range(sections):
            verts.append((cos[k], y, sin[k]))
            normals.append((0.0, y, 0.0))
            uvs.append((cu + 0.2 * cos[k], 0.75 + 0.2 * sin[k]))
        faces += [(centre, centre + 1 + k, centre + 1 + (k + 1) % sections) for k in range(sections)]
    verts, normals, faces = np.array(verts), np.array(normals), np.array(faces)
    # Wind every triangle counter-clockwise seen from outside (its corners' normals).
    tri = verts[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = (face_n * normals[faces].sum(axis=1)).sum(axis=1) < 0
    faces[flip] = faces[flip][:, ::-1]
    visual = trimesh.visual.TextureVisuals(uv=np.array(uvs))
    return trimesh.Trimesh(verts, faces, vertex_normals=normals, visual=visual, process=False)


def write_glb_with_normals(mesh: trimesh.Trimesh, path: Path, transform: np.ndarray | None = None) -> Path:
    """``mesh`` as a GLB with its NORMAL attribute, under a node with ``transform`` (4, 4)."""
    scene = trimesh.Scene()
    scene.add_geometry(mesh, node_name="part", transform=np.eye(4) if transform is None else transform)
    path.write_bytes(scene.export(file_type="glb", include_normals=True))
    return path
