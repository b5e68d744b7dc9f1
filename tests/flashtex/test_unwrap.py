from dataclasses import replace

import numpy as np
import pytest
import trimesh

import flashtex.mesh.unwrap as unwrap_module
from flashtex.mesh.load import load_mesh
from flashtex.mesh.normalize import normalize_mesh
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.mesh.unwrap import UnwrapError, split_faces, unwrap_uv


def mesh_of(tm: trimesh.Trimesh) -> Mesh:
    v, to_world = normalize_mesh(np.asarray(tm.vertices))
    return Mesh(v, np.asarray(tm.faces, dtype=np.int64), None, to_world, "t")


def test_split_faces_respects_part_size_and_covers_all():
    c = np.random.default_rng(0).uniform(size=(1000, 3))
    part = split_faces(c, 100)
    counts = np.bincount(part)
    assert counts.max() <= 100 and counts.sum() == 1000 and (counts > 0).all()
    assert (split_faces(c, 5000) == 0).all()


def test_unwrap_keeps_geometry_and_gives_uvs_in_unit_square():
    src = mesh_of(trimesh.creation.torus(1.0, 0.3, major_sections=24, minor_sections=12))
    out = unwrap_uv(src, resolution=512, faces_per_part=200)
    assert out.num_faces == src.num_faces
    np.testing.assert_array_equal(out.v_pos[out.t_pos_idx], src.v_pos[src.t_pos_idx])
    assert out.v_uv.dtype == np.float32 and out.v_uv.min() >= 0 and out.v_uv.max() <= 1
    np.testing.assert_array_equal(out.to_world, src.to_world)


def test_whole_mesh_xatlas_crash_is_survived_and_recovered():
    # xatlas segfaults on this exact mesh when charting it whole; the child dies, we retry in parts.
    src = mesh_of(trimesh.creation.icosphere(subdivisions=6))
    out = unwrap_uv(src, resolution=1024, faces_per_part=0)
    assert out.num_faces == 81920 and out.v_uv.min() >= 0 and out.v_uv.max() <= 1


def test_a_crashing_worker_gives_unwrap_error(tmp_path, monkeypatch):
    worker = tmp_path / "crash.py"
    worker.write_text("import os, signal\nos.kill(os.getpid(), signal.SIGSEGV)\n")
    monkeypatch.setattr(unwrap_module, "_WORKER", str(worker))
    with pytest.raises(UnwrapError, match="crashed with signal 11"):
        unwrap_uv(mesh_of(trimesh.creation.box()), resolution=256)


def test_unwrap_carries_normals_and_colours_over_hard_edges(tmp_path):
    path = tmp_path / "cube.obj"
    trimesh.creation.box().export(path, include_normals=False)
    src = load_mesh(path)  # split at its creases: 24 vertices, face normals
    src = replace(src, v_color=np.abs(src.v_nrm))  # a colour per side, to follow too
    out = unwrap_uv(src, resolution=256)
    np.testing.assert_array_equal(out.v_pos[out.t_pos_idx], src.v_pos[src.t_pos_idx])
    np.testing.assert_array_equal(out.v_nrm[out.t_pos_idx], src.v_nrm[src.t_pos_idx])
    np.testing.assert_array_equal(out.v_color[out.t_pos_idx], src.v_color[src.t_pos_idx])
