import io

import numpy as np
import pygltflib
import pytest
import trimesh
from gltf_check import assert_valid
from meshes import box_with_uv, hard_cube, hard_cylinder, write_glb_with_normals
from PIL import Image

from flashtex.core.color import linear_to_srgb, srgb_to_linear
from flashtex.mesh.load import load_mesh
from flashtex.mesh.normalize import up_axis_rotation
from flashtex.texture.bake import BakedMesh, TextureMaps, bake_field, ensure_uv, maps_from_mesh
from flashtex.texture.gltf import encode_maps, write_glb
from flashtex.texture.procedural import ProceduralField


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("gltf")
    src = trimesh.creation.annulus(0.5, 1.0, 0.6, sections=32)  # concave: a thick ring
    src.apply_scale(7.0)
    src.apply_translation([10, -3, 2])
    src.export(d / "ring.stl")
    mesh = ensure_uv(load_mesh(d / "ring.stl", up_axis="+Z"), resolution=512)
    baked = BakedMesh(mesh, bake_field(mesh, ProceduralField("checker", bump=0.4, metallic=0.8), 512))
    path = write_glb(baked, d / "ring.glb")
    return src, baked, path


def images_of(path):
    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    out = {}
    for img in g.images:
        view = g.bufferViews[img.bufferView]
        data = blob[view.byteOffset : view.byteOffset + view.byteLength]
        out[img.name.rsplit("_", 1)[-1] if not img.name.endswith("roughness") else "mr"] = np.asarray(
            Image.open(io.BytesIO(data)).convert("RGB")
        )
    return g, out


def test_glb_passes_the_khronos_validator(exported):
    report = assert_valid(exported[2])
    assert report["numWarnings"] == 0, report["messages"]


def test_material_and_attributes(exported):
    g, _ = images_of(exported[2])
    prim = g.meshes[0].primitives[0]
    assert prim.attributes.TANGENT is not None and prim.attributes.NORMAL is not None
    mat = g.materials[0]
    assert mat.pbrMetallicRoughness.baseColorTexture.index == 0
    assert mat.pbrMetallicRoughness.metallicRoughnessTexture.index == 1
    assert mat.normalTexture.index == 2
    assert mat.doubleSided is True  # rendered two-sided, so viewers must not cull the inside


def test_textures_read_back_hold_the_baked_values(exported):
    _, baked, path = exported
    _, images = images_of(path)
    encoded = encode_maps(baked)
    np.testing.assert_array_equal(images["color"], encoded["base_color"])
    np.testing.assert_array_equal(images["mr"], encoded["metallic_roughness"])
    np.testing.assert_array_equal(images["normal"], encoded["normal"])
    cov = baked.maps.coverage
    albedo = srgb_to_linear(images["color"] / 255.0)
    # 8-bit sRGB quantisation: at most half a code value in sRGB space.
    np.testing.assert_allclose(
        linear_to_srgb(albedo[cov]), linear_to_srgb(baked.maps.albedo[cov]), atol=0.5 / 255 + 1e-6
    )
    np.testing.assert_allclose(
        images["mr"][..., 2][cov] / 255.0, baked.maps.metallic[..., 0][cov], atol=0.5 / 255 + 1e-6
    )


def test_original_units_and_placement_are_restored_upright(exported):
    src, _, path = exported
    scene = trimesh.load(path)
    geom = next(iter(scene.geometry.values()))
    # The ring was declared +Z up: it comes back in its own units, standing upright in glTF's +Y up.
    upright = src.vertices @ up_axis_rotation("+Z").T
    np.testing.assert_allclose(geom.bounds, [upright.min(0), upright.max(0)], atol=1e-4)
    # trimesh reads the texture back as a PBR material with our UVs.
    assert geom.visual.uv.shape == (len(geom.vertices), 2)


def test_uv_round_trip_through_existing_uvs(tmp_path):
    src = box_with_uv()
    src.export(tmp_path / "box.glb")
    mesh = load_mesh(tmp_path / "box.glb")
    kept = ensure_uv(mesh, "auto", 512)
    assert kept is mesh
    path = write_glb(BakedMesh(kept, bake_field(kept, ProceduralField("stripes"), 512)), tmp_path / "out.glb")
    assert_valid(path)
    g = pygltflib.GLTF2().load(str(path))
    acc = g.accessors[g.meshes[0].primitives[0].attributes.TEXCOORD_0]
    view = g.bufferViews[acc.bufferView]
    uv = np.frombuffer(g.binary_blob()[view.byteOffset : view.byteOffset + view.byteLength], np.float32)
    np.testing.assert_allclose(np.sort(uv.reshape(-1, 2), axis=0), np.sort(mesh.v_uv, axis=0), atol=1e-6)


def test_srgb_round_trip():
    x = np.linspace(0, 1, 101)
    np.testing.assert_allclose(srgb_to_linear(linear_to_srgb(x)), x, atol=1e-9)


def test_a_written_glb_loads_back_with_all_its_maps(exported):
    """load_mesh keeps the PBR textures of a GLB and maps_from_mesh returns them: what ExportGLB
    wrote comes back within 8-bit quantisation (relight or re-export an existing result)."""
    from flashtex.texture.bake import maps_from_mesh

    _, baked, path = exported
    back = maps_from_mesh(load_mesh(path)).maps
    src = baked.maps
    assert back.resolution == src.resolution
    np.testing.assert_allclose(linear_to_srgb(back.albedo), linear_to_srgb(src.albedo), atol=1.5 / 255)
    np.testing.assert_allclose(back.roughness, src.roughness, atol=1.0 / 255)
    np.testing.assert_allclose(back.metallic, src.metallic, atol=1.0 / 255)
    assert np.abs(back.normal - src.normal).max() < 0.02
    assert np.unique(back.metallic.round(2)).size > 1  # the checker's two metals, not a constant


def test_maps_from_a_mesh_without_texture_is_a_clear_error():
    from flashtex.mesh.triangle_mesh import Mesh
    from flashtex.texture.bake import maps_from_mesh

    plain = Mesh(np.eye(3, dtype=np.float32), np.array([[0, 1, 2]]), name="tri")
    with pytest.raises(ValueError, match="'tri' has no UV-mapped base-colour texture"):
        maps_from_mesh(plain)


def glb_vertices(path) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) POSITION and NORMAL of the GLB's single primitive, read from its buffer."""
    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    attributes = g.meshes[0].primitives[0].attributes

    def read(index):
        acc = g.accessors[index]
        view = g.bufferViews[acc.bufferView]
        start = view.byteOffset + (acc.byteOffset or 0)
        return np.frombuffer(blob[start : start + 12 * acc.count], np.float32).reshape(-1, 3)

    return read(attributes.POSITION).astype(np.float64), read(attributes.NORMAL).astype(np.float64)


def constant_maps(res: int = 8) -> TextureMaps:
    grey = np.full((res, res, 1), 0.5, np.float32)
    flat = np.broadcast_to(np.array([0.0, 0.0, 1.0], np.float32), (res, res, 3)).copy()
    return TextureMaps(np.repeat(grey, 3, -1), grey, 0 * grey, flat, np.ones((res, res), bool))


def unmatched(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance from a row of ``a`` (position + normal, 6 values) to its nearest in ``b``."""
    return float(np.sqrt(((a[:, None] - b[None]) ** 2).sum(-1)).min(1).max())


@pytest.mark.parametrize("up_axis", ["+Y", "+Z"])
@pytest.mark.parametrize("make", [hard_cube, hard_cylinder])
def test_file_normals_are_exported_back(tmp_path, make, up_axis):
    # A node transform that rotates and scales unevenly: normals move by its inverse transpose.
    linear = trimesh.transformations.rotation_matrix(0.6, [1, 2, 3])[:3, :3] @ np.diag([2.0, 1.0, 0.5])
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = linear, [4.0, -2.0, 1.0]
    src = make()
    path = write_glb_with_normals(src, tmp_path / "src.glb", transform)
    mesh = load_mesh(path, up_axis=up_axis)
    out = write_glb(BakedMesh(mesh, constant_maps()), tmp_path / "out.glb")
    rot = up_axis_rotation(up_axis)  # the export stands the mesh upright in glTF (+Y up)
    pos = (np.asarray(src.vertices) @ linear.T + transform[:3, 3]) @ rot.T
    nrm = np.asarray(src.vertex_normals) @ np.linalg.inv(linear) @ rot.T
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    got_pos, got_nrm = glb_vertices(out)
    assert len(got_pos) == len(pos)  # nothing welded across a hard edge, nothing split
    assert np.abs(np.linalg.norm(got_nrm, axis=1) - 1).max() < 1e-6
    want, got = np.concatenate([pos, nrm], 1), np.concatenate([got_pos, got_nrm], 1)
    assert unmatched(got, want) < 1e-4 and unmatched(want, got) < 1e-4


@pytest.mark.parametrize("route", ["mesh_material", "bake", "bake_unwrapped"])
def test_an_untouched_hard_surface_glb_reexports_its_normals(tmp_path, route):
    src = hard_cube()
    image = Image.fromarray(np.full((16, 16, 3), 128, np.uint8))
    material = trimesh.visual.material.PBRMaterial(baseColorTexture=image)
    src.visual = trimesh.visual.TextureVisuals(uv=src.visual.uv, material=material)
    mesh = load_mesh(write_glb_with_normals(src, tmp_path / "src.glb"))
    if route == "mesh_material":  # MeshMaterial -> ExportGLB
        baked = maps_from_mesh(mesh)
    else:  # BakeUV (keeping the file's UVs, or a new xatlas atlas) -> ExportGLB
        mesh = ensure_uv(mesh, "auto" if route == "bake" else "always", resolution=512)
        baked = BakedMesh(mesh, bake_field(mesh, ProceduralField("position"), 512))
    got_pos, got_nrm = glb_vertices(write_glb(baked, tmp_path / "out.glb"))
    want, got = np.concatenate([src.vertices, src.vertex_normals], 1), np.concatenate([got_pos, got_nrm], 1)
    assert unmatched(got, want) < 1e-4 and unmatched(want, got) < 1e-4
