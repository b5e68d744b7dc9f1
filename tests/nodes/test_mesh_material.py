"""MeshMaterial through the real server: a GLB that ExportGLB wrote comes back with all its maps
(relight or re-export an existing result), and a mesh without a texture is a clear node error."""

from __future__ import annotations

import numpy as np
import trimesh
from graphs import export_glb, load_mesh, node
from meshes import box_with_uv

from flashtex.mesh.load import load_mesh as load_mesh_file
from flashtex.texture.bake import BakedMesh, bake_field, ensure_uv
from flashtex.texture.gltf import encode_maps, write_glb
from flashtex.texture.procedural import ProceduralField


def test_exported_glb_re_exports_with_the_same_maps(comfy, tmp_path):
    box_with_uv().export(tmp_path / "box.obj")
    mesh = ensure_uv(load_mesh_file(tmp_path / "box.obj"), "never", 512)
    baked = BakedMesh(mesh, bake_field(mesh, ProceduralField("checker", metallic=0.8, bump=0.3), 512))
    expected = encode_maps(baked)
    write_glb(baked, tmp_path / "result.glb")
    name = comfy.upload(tmp_path / "result.glb")
    g = {
        "1": load_mesh(name),
        "2": node("FlashTexMeshMaterial", mesh=["1", 0], max_resolution=4096),
        "3": export_glb(["2", 0], "flashtex/reexport"),
        "4": node("PreviewImage", images=["3", 1]),
        "5": node("PreviewImage", images=["3", 2]),
        "6": node(
            "FlashTexRenderTurntable",
            baked=["2", 0],
            orbit="light",
            frames=2,
            size=64,
            elevation_deg=15.0,
            exposure=1.0,
        ),
        "7": node("PreviewImage", images=["6", 0]),
    }
    result = comfy.run(g)
    assert result.ok, result.error_text()
    base = np.round(comfy.images(result, "4")[0] * 255)
    mr = np.round(comfy.images(result, "5")[0] * 255)
    assert np.abs(base - expected["base_color"]).max() <= 1
    assert np.abs(mr[..., 1:] - expected["metallic_roughness"][..., 1:]).max() <= 1
    frames = comfy.images(result, "7")
    assert len(frames) == 2 and np.abs(frames[0] - frames[1]).max() > 0.01  # the light turned


def test_mesh_without_texture_is_a_node_error(comfy, tmp_path):
    trimesh.creation.box().export(tmp_path / "plain.stl")
    g = {
        "1": load_mesh(comfy.upload(tmp_path / "plain.stl")),
        "2": node("FlashTexMeshMaterial", mesh=["1", 0], max_resolution=4096),
        "3": export_glb(["2", 0], "flashtex/none"),
    }
    result = comfy.run(g)
    assert (
        "FlashTex MeshMaterial: 'plain' has no UV-mapped base-colour texture"
        in (result.error["exception_message"])
    )
