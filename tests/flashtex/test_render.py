import numpy as np
import pytest
import torch
import trimesh
from meshes import hard_cube, hard_cylinder, write_glb_with_normals

from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.load import load_mesh
from flashtex.mesh.normalize import normalize_mesh
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.cameras import canonical_cameras, orbit_cameras
from flashtex.render.condition import CONDITION_MATERIALS, condition_image, render_light_condition
from flashtex.render.gbuffer import (
    RenderMesh,
    material_from_field,
    material_from_maps,
    shade_surface,
    surface,
)
from flashtex.render.shading import shade, shade_condition
from flashtex.texture.bake import bake_field, ensure_uv
from flashtex.texture.procedural import ProceduralField


@pytest.fixture(scope="module")
def sphere() -> Mesh:
    tm = trimesh.creation.icosphere(subdivisions=4)
    v, to_world = normalize_mesh(np.asarray(tm.vertices))
    return Mesh(v, np.asarray(tm.faces, dtype=np.int64), None, to_world, "sphere")


@pytest.fixture(scope="module")
def light() -> EnvironmentLight:
    return EnvironmentLight(studio_environment(128))


def gradient_p99(img: torch.Tensor, mask: torch.Tensor) -> float:
    gy, gx = np.gradient(img.numpy())
    inner = mask.numpy().copy()
    for axis in (0, 1):
        for shift in (-3, 3):
            inner &= np.roll(mask.numpy(), shift, axis=axis)
    return float(np.percentile(np.hypot(gx, gy)[inner], 99))


def test_light_condition_channels(sphere, light, device):
    img = render_light_condition(
        RenderMesh.from_mesh(sphere, device), canonical_cameras(), light.to(device), 256, 256
    )
    assert img.device.type == device.type
    img = img.cpu()
    assert img.shape == (4, 256, 256, 3) and img.dtype == torch.float32
    assert img.min() >= 0 and img.max() <= 1
    mask = img[0].amax(-1) > 0
    assert (img[0][~mask] == 0).all()
    r, g, b = (gradient_p99(img[0, ..., c], mask) for c in range(3))
    assert b > g > r


def test_light_condition_keeps_flashtex_shading_known_values():
    # LightControlNet was trained on FlashTex's own shading: the conditioning images must not move
    # when the user's shading (glTF's BRDF) changes. Values recorded at commit 18df631, before
    # shade followed glTF (torch rasteriser, 16 x 16, icosphere(3), studio map of 32 rows).
    tm = trimesh.creation.icosphere(subdivisions=3)
    v, to_world = normalize_mesh(np.asarray(tm.vertices))
    mesh = RenderMesh.from_mesh(Mesh(v, np.asarray(tm.faces, dtype=np.int64), None, to_world, "sphere"))
    light = EnvironmentLight(studio_environment(32))
    img = render_light_condition(mesh, orbit_cameras([30.0], [10.0]), light, 16, 16, backend="torch")[0]
    known = {
        (8, 8): [0.830306887626648, 0.896856427192688, 0.17682114243507385],
        (4, 8): [0.9204947352409363, 0.7126497030258179, 0.15794900059700012],
        (8, 3): [0.7366788983345032, 0.6438153982162476, 1.0],
        (12, 11): [0.27872878313064575, 0.17002640664577484, 0.05742035433650017],
        (5, 5): [0.9180310964584351, 0.6541531085968018, 0.18681150674819946],
        (10, 13): [0.25484582781791687, 0.21686120331287384, 0.0805550366640091],
    }
    for (i, j), rgb in known.items():
        torch.testing.assert_close(img[i, j], torch.tensor(rgb), rtol=1e-5, atol=1e-6)
    assert float(img.sum()) == pytest.approx(176.82611083984375, rel=1e-5)


def test_condition_image_uses_shade_condition_and_renders_use_shade(sphere, light):
    cams = orbit_cameras([20.0], [5.0])
    surf = surface(RenderMesh.from_mesh(sphere), cams, 32, 32, backend="torch")
    n, v = surf.normals[surf.mask], surf.view_dirs[surf.mask]
    ones = torch.ones_like(n)
    image = condition_image(surf, cams, light)
    for c, (metallic, roughness) in enumerate(CONDITION_MATERIALS):
        rgb = shade_condition(n, v, ones, ones[:, :1] * metallic, ones[:, :1] * roughness, light)
        assert torch.equal(image[..., c][surf.mask], rgb[:, 0].clamp(0.0, 1.0))
    mat = {"albedo": torch.full((*surf.mask.shape, 3), 0.5)}
    mat["metallic"], mat["roughness"] = mat["albedo"][..., :1] * 0.4, mat["albedo"][..., :1]
    rgb = shade_surface(surf, mat, light)[surf.mask]
    want = shade(
        n, v, mat["albedo"][surf.mask], mat["metallic"][surf.mask], mat["roughness"][surf.mask], light
    )
    torch.testing.assert_close(rgb, want, rtol=1e-6, atol=1e-7)  # image vs flat batch: round-off only
    old = shade_condition(
        n, v, mat["albedo"][surf.mask], mat["metallic"][surf.mask], mat["roughness"][surf.mask], light
    )
    assert float((rgb - old).abs().max()) > 0.01


def test_depth_mode_is_near_bright_and_normal_mode_faces_camera(sphere, light, device):
    rm, light = RenderMesh.from_mesh(sphere, device), light.to(device)
    cams = orbit_cameras([0.0], [0.0])
    depth = render_light_condition(rm, cams, light, 128, 128, mode="depth")[0, ..., 0].cpu()
    assert depth[64, 64] == pytest.approx(1.0, abs=0.02) and depth[0, 0] == 0
    assert 0.2 < depth[64, 64 + 20] < depth[64, 64]
    normal = render_light_condition(rm, cams, light, 128, 128, mode="normal")[0].cpu()
    torch.testing.assert_close(normal[64, 64], torch.tensor([0.5, 0.5, 1.0]), atol=0.02, rtol=0)
    assert normal[64, 64 + 40, 0] > 0.85 and normal[64 - 40, 64, 1] > 0.85  # right = red, up = green


def test_supersampling_smooths_edges(sphere, light):
    rm = RenderMesh.from_mesh(sphere)
    cams = orbit_cameras([0.0], [0.0])
    hard = render_light_condition(rm, cams, light, 64, 64, supersample=1)
    soft = render_light_condition(rm, cams, light, 64, 64, supersample=4)
    assert soft.shape == hard.shape
    levels = lambda x: len(torch.unique((x[0, ..., 0] > 0).float() + (x[0, ..., 0] > 0.02).float()))  # noqa: E731
    partial = ((soft[0, ..., 0] > 0) & (soft[0, ..., 0] < hard[0, ..., 0].max() * 0.2)).sum()
    assert partial > 0 and levels(soft) >= levels(hard)


def test_baked_maps_render_like_the_field(sphere, light, device):
    uv_mesh = ensure_uv(sphere, resolution=1024)
    field = ProceduralField("position", roughness=0.4, metallic=0.3)
    maps = bake_field(uv_mesh, field, 1024, device=device)
    rm, light = RenderMesh.from_mesh(uv_mesh, device), light.to(device)
    surf = surface(rm, orbit_cameras([30.0], [10.0]), 128, 128)
    a = shade_surface(surf, material_from_field(field, surf), light)
    b = shade_surface(surf, material_from_maps(maps, surf), light)
    inner = surf.mask
    assert (a[inner] - b[inner]).abs().mean() < 5e-3


def test_bad_mode(sphere, light):
    with pytest.raises(ValueError, match="mode must be one of"):
        render_light_condition(RenderMesh.from_mesh(sphere), canonical_cameras(), light, 8, 8, mode="rgb")


def test_render_size_is_bounded(sphere, light):
    with pytest.raises(ValueError, match="over the limit of 4096"):
        render_light_condition(
            RenderMesh.from_mesh(sphere), canonical_cameras(), light, 2048, 2048, supersample=4
        )


def cube_normals(corners: np.ndarray, face_n: np.ndarray) -> np.ndarray:
    return np.repeat(face_n[:, None], 3, axis=1)


def cylinder_normals(corners: np.ndarray, face_n: np.ndarray) -> np.ndarray:
    radial = corners * [1.0, 0.0, 1.0]  # the axis is y through the origin (centred bbox)
    radial /= np.maximum(np.linalg.norm(radial, axis=-1, keepdims=True), 1e-12)
    cap = np.abs(face_n[:, 1]) > 0.99
    return np.where(cap[:, None, None], face_n[:, None], radial)


def lambert(mesh: RenderMesh, cams) -> tuple[torch.Tensor, torch.Tensor]:
    """(N, H, W) shading of a white Lambert surface under one directional light, and the mask."""
    surf = surface(mesh, cams, 128, 128)
    light_dir = torch.nn.functional.normalize(torch.tensor([0.3, 0.8, 0.5]), dim=0)
    return (surf.normals @ light_dir).clamp(min=0.0), surf.mask


@pytest.mark.parametrize(("make", "analytic"), [(hard_cube, cube_normals), (hard_cylinder, cylinder_normals)])
def test_file_normals_shade_like_the_analytic_normals(tmp_path, make, analytic):
    mesh = load_mesh(write_glb_with_normals(make(), tmp_path / "m.glb"))
    # The reference: every triangle its own three vertices, with the surface's exact normals.
    corners = mesh.v_pos[mesh.t_pos_idx].astype(np.float64)
    face_n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    face_n /= np.linalg.norm(face_n, axis=1, keepdims=True)
    exact = RenderMesh(
        torch.from_numpy(corners.reshape(-1, 3).astype(np.float32)),
        torch.arange(3 * mesh.num_faces).reshape(-1, 3),
        torch.from_numpy(analytic(corners, face_n).reshape(-1, 3).astype(np.float32)),
    )
    cams = orbit_cameras([30.0, 150.0, 260.0], [25.0, -20.0, 60.0])
    got, mask = lambert(RenderMesh.from_mesh(mesh), cams)
    want, mask_exact = lambert(exact, cams)
    inner = mask & mask_exact
    for axis in (1, 2):  # away from the silhouette
        for shift in (-2, 2):
            inner &= torch.roll(mask, shift, dims=axis)
    assert inner.sum() > 0.1 * mask.numel()
    assert (got - want)[inner].abs().max() < 1.0 / 255.0
