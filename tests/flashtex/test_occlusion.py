import math

import numpy as np
import pytest
import torch
import trimesh

from flashtex.core.color import linear_to_display, srgb_to_linear_torch
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.normals import crease_normals
from flashtex.mesh.surface_points import SurfaceSampler
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.cameras import canonical_cameras
from flashtex.render.gbuffer import RenderMesh, surface
from flashtex.render.occlusion import (
    SPECULAR_LEVELS,
    OccludedLight,
    ShadowMaps,
    ViewOcclusion,
    occlusion_factors,
    sphere_directions,
)
from flashtex.render.raster_embree import MeshRaycaster
from flashtex.render.shading import shade
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.context import StepContext
from flashtex.stage2.reconstruction import ReconstructionTerm
from flashtex.texture.bake import ensure_uv


def hard_mesh(parts: list[trimesh.Trimesh]) -> Mesh:
    joined = trimesh.util.concatenate(parts)
    v = np.asarray(joined.vertices)
    vmapping, f, n = crease_normals(v, np.asarray(joined.faces), 30.0)
    return Mesh(v[vmapping].astype(np.float32), f, None, np.eye(4), "test", v_nrm=n)


@pytest.fixture(scope="module")
def block_on_slab() -> Mesh:
    """A tall block standing on a wide slab: the slab's top is shadowed next to the block."""
    slab = trimesh.creation.box([1.8, 0.2, 1.8])
    slab.apply_translation([0.0, -0.5, 0.0])
    block = trimesh.creation.box([0.4, 0.9, 0.4])
    block.apply_translation([0.0, 0.05, 0.0])
    return hard_mesh([slab, block])


@pytest.fixture(scope="module")
def ball() -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=3)
    return Mesh(s.vertices.astype(np.float32), s.faces.astype(np.int64))


def uniform_light() -> EnvironmentLight:
    return EnvironmentLight(torch.ones(32, 64, 3))


def surface_points(mesh: RenderMesh, count: int) -> tuple[torch.Tensor, torch.Tensor]:
    sampler = SurfaceSampler(mesh.v_pos, mesh.t_pos_idx)
    face, bary = sampler.sample(count, torch.Generator().manual_seed(0))
    p = sampler.points(face, bary)
    v = mesh.v_pos[mesh.t_pos_idx[face]]
    n = torch.nn.functional.normalize(torch.linalg.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), dim=-1)
    return p, n


def test_sphere_directions_cover_the_sphere_evenly():
    d = sphere_directions(512)
    assert d.shape == (512, 3) and d.dtype == torch.float32
    torch.testing.assert_close(d.norm(dim=-1), torch.ones(512))
    # Every hemisphere holds half of them.
    for axis in torch.eye(3):
        assert abs(int((d @ axis > 0).sum()) - 256) <= 2
    with pytest.raises(ValueError, match="count"):
        sphere_directions(0)


def test_a_convex_mesh_never_shadows_itself(ball):
    rm = RenderMesh.from_mesh(ball)
    p, n = surface_points(rm, 2000)
    shadows = ShadowMaps(rm, sphere_directions(128))
    vis = shadows.visibility(p, n)
    above = (n @ shadows.directions.T) > 0.1
    assert vis.shape == (2000, len(shadows.directions))
    assert float(vis[above].mean()) > 0.995  # no shadow acne
    assert float(vis[(n @ shadows.directions.T) < 0].max()) == 0.0  # below the horizon
    kd, ks = occlusion_factors(shadows, p, n, n, uniform_light())
    assert float((kd - 1).abs().max()) < 0.02 and float((ks - 1).abs().max()) < 0.05


def test_shadow_maps_agree_with_ray_casting(block_on_slab):
    """An independent check: Embree rays from each point towards each direction."""
    rm = RenderMesh.from_mesh(block_on_slab)
    p, n = surface_points(rm, 1500)
    shadows = ShadowMaps(rm, sphere_directions(64))
    vis = shadows.visibility(p, n).numpy()
    d = shadows.directions.numpy()
    caster = MeshRaycaster(rm.v_pos, rm.t_pos_idx)
    origins = (p + 1e-4 * n).double().numpy()
    hit = np.zeros(vis.shape, bool)
    for k in range(len(d)):
        face, _, _ = caster.intersect(origins, np.repeat(d[k : k + 1], len(origins), 0))
        hit[:, k] = face >= 0
    above = (n.numpy() @ d.T) > 0.1
    truth = ~hit
    agree = (vis > 0.5) == truth
    assert truth[above].mean() < 0.97  # the scene does shadow itself
    assert agree[above].mean() > 0.98


def test_the_slab_is_darker_beside_the_block_than_at_its_edge(block_on_slab):
    rm = RenderMesh.from_mesh(block_on_slab)
    up = torch.tensor([[0.0, 1.0, 0.0]]).expand(2, 3)
    points = torch.tensor([[0.3, -0.4, 0.0], [0.85, -0.4, 0.85]])  # next to the block, far corner
    light = uniform_light()
    shadows = ShadowMaps(rm)
    kd, ks = occlusion_factors(shadows, points, up, up, light)
    assert kd[0].max() < 0.85 and kd[1].min() > 0.93
    # With the mesh as bright as the sky, hiding the sky changes nothing.
    kd_lit, _ = occlusion_factors(shadows, points, up, up, light, indirect=torch.ones(3))
    torch.testing.assert_close(kd_lit, torch.ones(2, 3), atol=0.02, rtol=0)
    shaded = OccludedLight(light, kd, ks)
    n, v = up, up
    a, m, r = torch.full((2, 3), 0.8), torch.zeros(2, 1), torch.full((2, 1), 0.6)
    dark, open_sky = shade(n, v, a, m, r, shaded), shade(n, v, a, m, r, light)
    assert bool((dark[0] < open_sky[0] * 0.9).all())
    torch.testing.assert_close(dark[1], open_sky[1], atol=0.05 * float(open_sky[1].max()), rtol=0)


def test_occluded_light_interpolates_the_specular_ratio_in_roughness():
    light = uniform_light()
    levels = len(SPECULAR_LEVELS)
    ratios = torch.linspace(0.0, 1.0, levels)[None, :, None].expand(3, levels, 3).contiguous()
    occ = OccludedLight(light, torch.ones(3, 3), ratios)
    r = torch.tensor([[0.0, 1.0, 0.0]]).expand(3, 3)
    rough = torch.tensor([[0.1], [(SPECULAR_LEVELS[0] + SPECULAR_LEVELS[1]) / 2], [1.0]])
    got = occ.specular(r, rough) / light.specular(r, rough)
    step = 1.0 / (levels - 1)
    torch.testing.assert_close(got[:, 0], torch.tensor([0.0, step / 2, 1.0]))
    torch.testing.assert_close(occ.diffuse(r), light.diffuse(r))


def test_view_occlusion_finds_its_own_pixels_again(block_on_slab):
    rm = RenderMesh.from_mesh(block_on_slab)
    cams = canonical_cameras()
    views = ViewOcclusion(rm, cams, 48, uniform_light(), shadows=ShadowMaps(rm, sphere_directions(64), 128))
    surf = surface(rm, cams, 48, 48)
    occ = views.light_for(surf.points, surf.mask)
    torch.testing.assert_close(occ.diffuse_ratio, views.maps[surf.mask][:, :3])
    assert float(occ.diffuse_ratio.min()) < 0.8  # the shadowed slab is among them


class Uniform(torch.nn.Module):
    """A material field of one trainable albedo, dielectric, roughness 0.7."""

    def __init__(self, albedo: float) -> None:
        super().__init__()
        self.albedo = torch.nn.Parameter(torch.tensor(albedo))

    def forward(self, p: torch.Tensor) -> dict[str, torch.Tensor]:
        ones = torch.ones(len(p), 1)
        normal = torch.cat([0 * ones, 0 * ones, ones], 1)
        return {
            "albedo": self.albedo * ones.expand(-1, 3),
            "metallic": 0 * ones,
            "roughness": 0.7 * ones,
            "normal": normal,
        }


def test_the_reconstruction_explains_shadowed_references_only_with_occlusion(block_on_slab):
    """References with contact shadows of a uniform albedo: with occlusion on, the true material
    reproduces them; without it, the shadows are left for the albedo to explain."""
    mesh = ensure_uv(block_on_slab, "auto", 256)
    rm = RenderMesh.from_mesh(mesh)
    light, cams, res = uniform_light(), canonical_cameras(), 48
    surf = surface(rm, cams, res, res)
    m = surf.mask
    truth = Uniform(0.6)(surf.points[m])
    # The term lets blocked directions see the references' mean radiance: make references that
    # are consistent with that (a fixed point, reached in a few rounds).
    indirect = torch.zeros(3)
    shadows = ShadowMaps(rm)
    for _ in range(4):
        occ = ViewOcclusion(rm, cams, res, light, indirect, shadows).light_for(surf.points, m)
        args = (truth["albedo"], truth["metallic"], truth["roughness"], occ)
        rgb = shade(surf.normals[m], surf.view_dirs[m], *args).detach()
        indirect = srgb_to_linear_torch(linear_to_display(rgb)).mean(0)
    refs = torch.zeros(*m.shape, 3)
    refs[m] = linear_to_display(rgb)
    loss = {}
    for on in (False, True):
        term = ReconstructionTerm(
            refs, cams, light, jitter_deg=0.0, pixel_jitter=0.0, ssim_weight=0.0, occlusion=on
        )
        field = Uniform(0.6)
        cfg = OptimizeConfig(resolution=res)
        value = term(StepContext(0, field, rm, cfg, torch.Generator().manual_seed(0)))
        value.backward()
        assert field.albedo.grad is not None and math.isfinite(float(field.albedo.grad))
        loss[on] = float(value.detach())
    assert loss[True] < 1e-3 * loss[False]
    assert loss[False] > 0.5  # lambda_recon 1000 x the mean squared shadow
