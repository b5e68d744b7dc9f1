"""Asset zips unpacked into one folder, their mesh found; hostile zips refused with nothing written."""

from __future__ import annotations

import os
import zipfile

import numpy as np
import pytest
from hostile_zips import HOSTILE_ZIPS, snapshot
from mesh_corpus import BOX_AREA, triangle_area, write_gltf_zip

from flashtex.mesh.asset_zip import MARKER, ZipLimits, unpack_asset_zip
from flashtex.mesh.load import load_mesh
from flashtex.mesh.triangle_mesh import MeshError


def world_area(mesh) -> float:
    scale = float(np.cbrt(abs(np.linalg.det(mesh.to_world[:3, :3]))))
    return triangle_area(mesh.v_pos, mesh.t_pos_idx) * scale**2


def test_a_gltf_zip_unpacks_into_one_folder_and_its_mesh_loads(tmp_path):
    root = tmp_path / "input" / "3d"
    root.mkdir(parents=True)
    archive = write_gltf_zip(tmp_path, "my chair.zip")
    out = unpack_asset_zip(archive, root)
    assert out.folder.startswith("my_chair_") and len(out.folder) == len("my_chair_") + 8
    assert out.mesh == f"{out.folder}/chair/scene.gltf" and out.files == 3
    assert sorted(p.name for p in (root / out.folder).rglob("*") if p.is_file()) == [
        MARKER,
        "base.png",
        "scene.bin",
        "scene.gltf",
    ]
    assert world_area(load_mesh(root / out.mesh)) == pytest.approx(BOX_AREA)
    before = snapshot(root)
    assert unpack_asset_zip(archive, root) == out  # the same download again: nothing new
    assert snapshot(root) == before


def test_an_obj_zip_selects_the_obj_and_lists_every_mesh(tmp_path):
    root = tmp_path / "3d"
    root.mkdir()
    obj = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n"
    with zipfile.ZipFile(tmp_path / "kit.zip", "w") as z:
        z.writestr("extras/lod1/low.stl", b"solid x\nendsolid x\n")
        z.writestr("model.obj", obj)
        z.writestr("model.mtl", "newmtl a\nKd 1 0 0\n")
        z.writestr("model.ply", "ply\n")
    out = unpack_asset_zip(tmp_path / "kit.zip", root)
    assert out.meshes == tuple(f"{out.folder}/{m}" for m in ("model.obj", "model.ply", "extras/lod1/low.stl"))
    assert load_mesh(root / out.mesh).num_faces == 1


@pytest.mark.parametrize("case", list(HOSTILE_ZIPS))
def test_hostile_zips_are_refused_in_the_packs_words_and_nothing_is_written(tmp_path, case):
    root = tmp_path / "input" / "3d"
    root.mkdir(parents=True)
    (root / "earlier.glb").write_bytes(b"an earlier upload")
    write, message = HOSTILE_ZIPS[case]
    archive = write(tmp_path / "asset.zip")
    before, outside = snapshot(root), snapshot(tmp_path.parent)
    with pytest.raises(MeshError, match=message) as caught:
        unpack_asset_zip(archive, root, limits=ZipLimits(max_files=10))
    assert str(caught.value).startswith("'asset.zip' cannot be unpacked: ")
    assert snapshot(root) == before and snapshot(tmp_path.parent) == outside
    assert not os.path.exists(tmp_path / "evil.obj") and not os.path.exists("/etc/evil.obj")
