import numpy as np
import pytest
import torch
import trimesh

from flashtex.bake import bake_field, ensure_uv
from flashtex.cameras import canonical_cameras, orbit_cameras
from flashtex.environments import studio_environment
from flashtex.envlight import EnvironmentLight
from flashtex.mesh import Mesh, normalize_mesh
from flashtex.procedural import ProceduralField
from flashtex.render import (
    RenderMesh,
    material_from_field,
    material_from_maps,
    render_light_condition,
    shade_surface,
    surface,
)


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
