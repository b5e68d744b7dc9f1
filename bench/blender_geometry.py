"""Blender's importers as the independent reference for geometry (runs in .venv-blender's Python).

``python bench/blender_geometry.py JOB.json`` reads ``{"pairs": [[source, export], ...],
"samples": N}`` and writes ``JOB.out.json``: per pair, the surface area Blender's importer gives
each file (world space, after every object transform, of the triangles Blender draws: its loop
triangles; ``*_polygon_area`` is Blender's own polygon measure, which for a non-planar quad is
its projection's area, smaller than either way of cutting it), and
the mean distance between the two surfaces (N area-weighted samples on each, nearest point on
the other, both ways averaged), as a fraction of the source's bounding-box diagonal. A file
Blender cannot import gets its error instead.

OBJ and PLY are imported with glTF's axes (forward -Z, up Y), so they sit where the pack's
export of them, read by the glTF importer, sits.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector
from mathutils.bvhtree import BVHTree


def import_file(path: str) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ext = Path(path).suffix.lower()
    if ext in (".glb", ".gltf"):
        bpy.ops.import_scene.gltf(filepath=path)
    elif ext == ".obj":
        bpy.ops.wm.obj_import(filepath=path, forward_axis="NEGATIVE_Z", up_axis="Y")
    elif ext == ".ply":
        bpy.ops.wm.ply_import(filepath=path, forward_axis="NEGATIVE_Z", up_axis="Y")
    elif ext == ".stl":
        bpy.ops.wm.stl_import(filepath=path, forward_axis="NEGATIVE_Z", up_axis="Y")
    else:
        raise ValueError(f"no importer for {ext}")


def world_surface() -> tuple[float, np.ndarray, np.ndarray]:
    """Blender's polygon area summed, and the (V, 3) vertices and (T, 3) loop triangles, world space."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    area, verts, tris, offset = 0.0, [], [], 0
    for obj in bpy.context.scene.objects:
        if obj.type != "MESH":
            continue
        evaluated = obj.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        mesh.transform(obj.matrix_world)
        area += sum(p.area for p in mesh.polygons)
        mesh.calc_loop_triangles()
        v = np.array([tuple(x.co) for x in mesh.vertices], np.float64).reshape(-1, 3)
        t = np.array([tuple(lt.vertices) for lt in mesh.loop_triangles], np.int64).reshape(-1, 3)
        verts.append(v)
        tris.append(t + offset)
        offset += len(v)
        evaluated.to_mesh_clear()
    if not verts:
        raise ValueError("the import made no mesh object")
    if not sum(len(t) for t in tris):  # Blender's PLY importer drops faces that repeat a vertex
        raise ValueError("the import made no faces")
    return area, np.concatenate(verts), np.concatenate(tris)


def sample(v: np.ndarray, t: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    tri = v[t]
    weights = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    pick = rng.choice(len(t), size=n, p=weights / weights.sum())
    a, b = rng.random(n), rng.random(n)
    flip = a + b > 1
    a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
    p = tri[pick]
    return p[:, 0] + a[:, None] * (p[:, 1] - p[:, 0]) + b[:, None] * (p[:, 2] - p[:, 0])


def mean_distance(points: np.ndarray, v: np.ndarray, t: np.ndarray) -> float:
    tree = BVHTree.FromPolygons([tuple(x) for x in v], [tuple(x) for x in t])
    return float(np.mean([(tree.find_nearest(Vector(p))[0] - Vector(p)).length for p in points]))


def compare(source: str, export: str, samples: int) -> dict:
    row: dict = {"source": source, "export": export}
    surfaces = {}
    for key, path in (("source", source), ("export", export)):
        try:
            import_file(path)
            surfaces[key] = world_surface()
        except Exception as exc:  # Blender's importers raise RuntimeError and others
            row[f"{key}_error"] = f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1][:300]}"
    for key, (area, v, t) in surfaces.items():
        tri = v[t]
        row[f"{key}_area"] = float(
            0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
        )
        row[f"{key}_polygon_area"] = area
    if len(surfaces) == 2:
        (_, vs, ts), (_, ve, te) = surfaces["source"], surfaces["export"]
        rng = np.random.default_rng(0)
        diagonal = float(np.linalg.norm(vs.max(0) - vs.min(0)))
        there = mean_distance(sample(ve, te, samples, rng), vs, ts)
        back = mean_distance(sample(vs, ts, samples, rng), ve, te)
        row["mean_distance"] = 0.5 * (there + back) / diagonal
    return row


def main() -> None:
    job = Path(sys.argv[-1])
    spec = json.loads(job.read_text())
    rows = [compare(s, e, int(spec.get("samples", 4000))) for s, e in spec["pairs"]]
    job.with_suffix(".out.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
