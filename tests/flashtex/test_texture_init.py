import numpy as np
import pytest
import torch
import trimesh
from meshes import write_painted_box

from flashtex.mesh.load import load_mesh
from flashtex.stage2.init_from_colors import fit_albedo, has_colours, surface_colours
from flashtex.texture.hashgrid import HashGridConfig, HashGridField


def textured_box(tmp_path):
    return load_mesh(write_painted_box(tmp_path / "tex.glb"))


def test_texture_and_vertex_colours_are_loaded(tmp_path):
    mesh = textured_box(tmp_path)
    assert mesh.texture is not None and mesh.texture.shape == (64, 64, 3) and has_colours(mesh)
    np.testing.assert_allclose(mesh.texture[0, 0], [0.578, 0.021, 0.021], atol=0.01)  # sRGB 200/40 -> linear
    ball = trimesh.creation.icosphere(subdivisions=1)
    ball.visual.vertex_colors = np.tile([255, 128, 0, 255], (len(ball.vertices), 1))
    ball.export(tmp_path / "vc.ply")
    vc = load_mesh(tmp_path / "vc.ply")
    assert vc.v_color is not None and not has_colours(load_mesh_plain(tmp_path))
    np.testing.assert_allclose(vc.v_color[0], [1.0, 0.216, 0.0], atol=0.01)


def load_mesh_plain(tmp_path):
    trimesh.creation.box().export(tmp_path / "plain.stl")
    return load_mesh(tmp_path / "plain.stl")


def test_fit_albedo_reproduces_the_texture(tmp_path):
    mesh = textured_box(tmp_path)
    field = HashGridField(HashGridConfig(levels=8, log2_table_size=14))
    fitted, err = fit_albedo(field, mesh, steps=60, points=8192)
    assert err < 2e-3
    face = torch.arange(mesh.num_faces)
    bary = torch.full((mesh.num_faces, 3), 1 / 3)
    pts = torch.einsum("nk,nkc->nc", bary, torch.from_numpy(mesh.v_pos)[torch.from_numpy(mesh.t_pos_idx)])
    want = surface_colours(mesh, face, bary).clamp(0.03, 0.8)
    got = fitted(pts)["albedo"].detach()
    assert (got - want).abs().max() < 0.1
    assert not torch.equal(field.encoding.table, fitted.encoding.table)  # the input is untouched


def test_no_colours_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="no texture or vertex colours"):
        field = HashGridField(HashGridConfig(levels=2, log2_table_size=10))
        fit_albedo(field, load_mesh_plain(tmp_path), steps=1)
