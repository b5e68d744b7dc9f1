import struct

import numpy as np
import pytest
import trimesh

import flashtex.mesh.header as mesh_header
from flashtex.mesh.header import count_faces
from flashtex.mesh.load import load_mesh
from flashtex.mesh.triangle_mesh import MeshError


@pytest.mark.parametrize("ext", ["stl", "ply", "glb", "gltf", "obj"])
def test_counts_match_the_loaded_mesh(tmp_path, ext):
    mesh = trimesh.creation.icosphere(subdivisions=2)
    path = tmp_path / f"ball.{ext}"
    mesh.export(path)
    assert count_faces(path) == len(mesh.faces) == load_mesh(path).num_faces


def test_ascii_stl_counts_facets(tmp_path):
    path = tmp_path / "ascii.stl"
    path.write_text(trimesh.exchange.stl.export_stl_ascii(trimesh.creation.box()))
    assert count_faces(path) == 12


def test_glb_counts_every_primitive_once(tmp_path):
    scene = trimesh.Scene([trimesh.creation.box(), trimesh.creation.icosphere(subdivisions=1)])
    path = tmp_path / "two.glb"
    scene.export(path)
    assert count_faces(path) == 12 + 80


@pytest.mark.parametrize("chunk", [1, 2, 3, 5, 8, 13, 1 << 20])
def test_obj_lines_are_counted_across_chunk_boundaries(tmp_path, monkeypatch, chunk):
    monkeypatch.setattr(mesh_header, "_CHUNK", chunk)
    path = tmp_path / "q.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n  f 1 2 3\nvn 0 0 1\nf 1 3 2\n# f 9 9 9\nf 3 2 1")
    assert count_faces(path) == 4


def test_header_count_refuses_before_parsing(tmp_path):
    path = tmp_path / "huge.stl"
    with open(path, "wb") as f:  # sparse: 50 million zero triangles, nothing on disk
        f.write(b"\0" * 80 + struct.pack("<I", 50_000_000))
        f.truncate(84 + 50 * 50_000_000)
    assert count_faces(path) == 50_000_000
    with pytest.raises(MeshError, match="has 50000000 triangles, over the limit of 1000"):
        load_mesh(path, max_faces=1000)


@pytest.mark.parametrize("data", [b"", b"junk", b"glTF\x02\x00\x00\x00" + b"\xff" * 12, b"solid\nendsolid"])
def test_unreadable_or_empty_headers_give_none_or_zero(tmp_path, data):
    for ext in ("stl", "ply", "glb", "gltf"):
        path = tmp_path / f"bad.{ext}"
        path.write_bytes(data)
        assert count_faces(path) in (None, 0)


def test_binary_stl_with_a_count_that_does_not_match_its_size_is_not_trusted(tmp_path):
    path = tmp_path / "lying.stl"
    path.write_bytes(b"\0" * 80 + struct.pack("<I", 10**9) + np.zeros(50, np.uint8).tobytes())
    assert count_faces(path) is None
