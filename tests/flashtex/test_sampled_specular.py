import numpy as np
import pytest
import torch
import trimesh

from flashtex.light.builtin import studio_environment
from flashtex.light.ggx import fg_lookup
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.normals import crease_normals
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.cameras import canonical_cameras
from flashtex.render.gbuffer import RenderMesh, render_views, surface
from flashtex.render.occlusion import ShadowMaps
from flashtex.render.raster import available_backends
from flashtex.render.sampled_specular import (
    SampledSpecular,
    ViewRadiance,
    blocker_for,
    mesh_blocking,
    sample_points,
    shade_sampled,
)
from flashtex.render.shading import dot, shade
from flashtex.stage2.config import OptimizeConfig, compose_recipe
from flashtex.stage2.train import train_texture
from flashtex.texture.hashgrid import HashGridConfig, HashGridField
from flashtex.texture.procedural import ProceduralField

needs_embree = pytest.mark.skipif("embree" not in available_backends(), reason="needs embreex")


def random_points(count: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    n = torch.nn.functional.normalize(torch.randn(count, 3, generator=g), dim=-1)
    v = torch.nn.functional.normalize(n + 0.7 * torch.randn(count, 3, generator=g), dim=-1)
    v = torch.where((n * v).sum(-1, keepdim=True) < 0.1, n, v)
    albedo = torch.rand(count, 3, generator=g)
    metallic = (torch.rand(count, 1, generator=g) > 0.5).float()
    roughness = 0.1 + 0.8 * torch.rand(count, 1, generator=g)
    return n, v, albedo, metallic, roughness


@pytest.fixture(scope="module")
def wall_and_plate() -> Mesh:
    """A metal plate lying in front of a tall wall: the plate's reflection holds the wall."""
    plate = trimesh.creation.box([1.6, 0.1, 1.0])
    plate.apply_translation([0.0, -0.4, 0.2])
    wall = trimesh.creation.box([1.6, 1.0, 0.15])
    wall.apply_translation([0.0, 0.05, -0.45])
    joined = trimesh.util.concatenate([plate, wall])
    v = np.asarray(joined.vertices)
    vmapping, f, n = crease_normals(v, np.asarray(joined.faces), 30.0)
    return Mesh(v[vmapping].astype(np.float32), f, None, np.eye(4), "wall", v_nrm=n)


def test_sample_points_are_deterministic_strata_in_the_unit_square():
    a = sample_points(5, 8, torch.tensor([0.1, 0.7]))
    b = sample_points(5, 8, torch.tensor([0.1, 0.7]))
    assert a.shape == (5, 8, 2) and torch.equal(a, b)
    assert bool(((a >= 0) & (a < 1)).all())
    # Each point's set is a Hammersley set moved modulo 1: one sample in each eighth along u.
    strata = torch.sort((a[..., 0] * 8).floor(), dim=-1).values
    assert torch.equal(strata, torch.arange(8.0).expand(5, 8))
    with pytest.raises(ValueError, match="samples"):
        sample_points(5, 0, torch.zeros(2))


def test_with_nothing_in_the_way_it_is_the_split_sum():
    n, v, albedo, metallic, roughness = random_points(500)
    light = EnvironmentLight(studio_environment(32))
    xi = sample_points(500, 4, torch.tensor([0.3, 0.6]))
    nothing = lambda dirs, r: torch.zeros_like(dirs)  # noqa: E731
    got = shade_sampled(n, v, albedo, metallic, roughness, light, xi, nothing)
    torch.testing.assert_close(got, shade(n, v, albedo, metallic, roughness, light), rtol=1e-5, atol=1e-6)


def test_a_uniform_change_adds_its_fresnel_weighted_share_unbiased():
    """What arrives changes by X everywhere: over the steps' shifts the estimate converges to the
    split sum plus X (f0 A + B), the FG table's own weights (f0 = 0.04 or the metal's colour)."""
    n, v, albedo, metallic, roughness = random_points(400, seed=1)
    sky = EnvironmentLight(torch.full((16, 32, 3), 0.2))
    split = shade(n, v, albedo, metallic, roughness, sky)
    mean, draws = 0, 32
    for i in range(draws):
        xi = sample_points(400, 4, torch.tensor([(i + 0.5) / draws, (i * 0.618) % 1.0]))
        change = lambda dirs, r: torch.full_like(dirs, 0.5)  # noqa: E731
        mean = mean + shade_sampled(n, v, albedo, metallic, roughness, sky, xi, change) / draws
    a, b = fg_lookup(dot(n, v).clamp(min=1e-4), roughness.clamp(0.08, 1))
    f0 = 0.04 * (1 - metallic) + albedo * metallic
    expected = 0.5 * (f0 * a + b)
    torch.testing.assert_close((mean - split).mean(0), expected.mean(0), rtol=0.02, atol=1e-4)
    # Point by point it is one estimate among the strata, close to the table on average only.
    assert float(((mean - split) - expected).abs().mean()) < 0.1 * float(expected.mean())


def test_view_radiance_takes_the_colour_of_the_views_that_see_a_point(wall_and_plate):
    rm = RenderMesh.from_mesh(wall_and_plate)
    cams = canonical_cameras()[:1]
    surf = surface(rm, cams, 32, 32)
    colour = torch.rand(1, 32, 32, 3)
    views = ViewRadiance(cams, surf.vis.depth, colour, torch.tensor([9.0, 9.0, 9.0]))
    got = views(surf.points[surf.mask])
    torch.testing.assert_close(got, colour[surf.mask])
    # A point behind the wall, which the front view does not see, takes the fallback.
    hidden = torch.tensor([[0.0, 0.05, -0.6]])
    torch.testing.assert_close(views(hidden), torch.tensor([[9.0, 9.0, 9.0]]))


@needs_embree
def test_shadow_maps_agree_with_exact_rays(wall_and_plate):
    from flashtex.render.raster_embree import RayBlocker

    rm = RenderMesh.from_mesh(wall_and_plate)
    surf = surface(rm, canonical_cameras()[:1], 48, 48)
    p, n = surf.points[surf.mask], surf.normals[surf.mask]
    g = torch.Generator().manual_seed(0)
    dirs = torch.nn.functional.normalize(n[:, None] + 0.8 * torch.randn(len(p), 6, 3, generator=g), dim=-1)
    free_maps, hit_maps = ShadowMaps(rm).along(p, n, dirs)
    free_rays, hit_rays = RayBlocker(rm.v_pos, rm.t_pos_idx).along(p, n, dirs)
    assert 0.05 < float(1 - free_rays.mean()) < 0.95  # the scene blocks some of the rays
    agree = ((free_maps > 0.5) == (free_rays > 0.5)).float().mean()
    assert float(agree) > 0.9
    both = (free_maps < 0.5) & (free_rays < 0.5)
    # The rays find the first surface they hit; a map only the one nearest the sky along its own
    # direction (the wall's back, not its front): the same part, not the same face.
    on_wall = lambda hit: hit[..., 2] < -0.3  # noqa: E731
    assert float((on_wall(hit_maps[both]) == on_wall(hit_rays[both])).float().mean()) > 0.9
    # Below the horizon nothing is free.
    down = -n[:, None].expand_as(dirs)
    assert float(ShadowMaps(rm).along(p, n, down)[0].max()) == 0.0


def test_the_plate_reflects_the_wall_and_the_split_sum_does_not(wall_and_plate):
    """Under a dark sky with a bright ring at the horizon, a red wall seen in a mirror-like plate."""
    rm = RenderMesh.from_mesh(wall_and_plate)
    cams = canonical_cameras()[:1]
    surf = surface(rm, cams, 48, 48)
    m = surf.mask
    plate = surf.points[m][:, 1] < -0.34
    env = torch.full((32, 64, 3), 0.05)
    light = EnvironmentLight(env)
    red = torch.zeros(1, 48, 48, 3)
    red[..., 0] = 1.0
    views = ViewRadiance(cams, surf.vis.depth, red, torch.zeros(3))
    specular = SampledSpecular(light, blocker_for(rm, lambda: ShadowMaps(rm)), views, samples=8)
    material = {"albedo": torch.ones(int(m.sum()), 3), "metallic": torch.ones(int(m.sum()), 1),
                "roughness": torch.full((int(m.sum()), 1), 0.2)}  # fmt: skip
    args = (surf.points[m], surf.normals[m], surf.normals[m], surf.view_dirs[m], material, light)
    rgb = specular.shade(*args, torch.tensor([0.2, 0.4]))
    split = shade(surf.normals[m], surf.view_dirs[m], material["albedo"], material["metallic"],
                  material["roughness"], light)  # fmt: skip
    # Some of the plate sees the wall: red there, and only there, not in the split sum.
    redness = (rgb[:, 0] - rgb[:, 1])[plate]
    assert float(redness.max()) > 0.3
    assert float((split[:, 0] - split[:, 1]).abs().max()) < 1e-5


def test_a_seeded_sampled_run_is_reproducible_and_fits(wall_and_plate):
    rm = RenderMesh.from_mesh(wall_and_plate)
    light = EnvironmentLight(studio_environment(32))
    cams = canonical_cameras()
    refs = render_views(rm, ProceduralField("checker", 2.0, roughness=0.3, metallic=0.9), cams, light, 32)
    config = OptimizeConfig(iterations=12, resolution=32, occlusion=True, jitter_deg=0.0, specular="sampled",
                            pixel_fraction=0.5, seed=3)  # fmt: skip
    runs = [
        train_texture(
            wall_and_plate, HashGridField(HashGridConfig(levels=4, log2_table_size=10, ranges="gltf")),
            refs, cams, light, config, warmup=12,
        ).losses
        for _ in range(2)
    ]  # fmt: skip
    assert runs[0] == runs[1]
    assert runs[0][-1]["recon"] < runs[0][0]["recon"]


def test_the_setting_is_checked():
    with pytest.raises(ValueError, match="specular must be one of"):
        OptimizeConfig(specular="mirror").validate()
    with pytest.raises(ValueError, match="specular_samples"):
        OptimizeConfig(specular="sampled", specular_samples=0).validate()


def test_mesh_blocking_is_zero_where_the_sky_is_free(wall_and_plate):
    rm = RenderMesh.from_mesh(wall_and_plate)
    p = torch.tensor([[0.0, -0.34, 0.5]])  # on the plate, in front
    n = torch.tensor([[0.0, 1.0, 0.0]])
    up = torch.tensor([[[0.0, 1.0, 0.0], [0.0, 0.2, 1.0]]])
    up = torch.nn.functional.normalize(up, dim=-1)
    light = EnvironmentLight(torch.full((16, 32, 3), 0.3))
    change = mesh_blocking(light, ShadowMaps(rm), p, n, lambda q: torch.ones_like(q))(
        up, torch.full((1, 2, 1), 0.3)
    )
    torch.testing.assert_close(change, torch.zeros(1, 2, 3), atol=1e-6, rtol=0)
    towards_wall = torch.nn.functional.normalize(torch.tensor([[[0.0, 0.4, -1.0]]]), dim=-1)
    change = mesh_blocking(light, ShadowMaps(rm), p, n, lambda q: torch.ones_like(q))(
        towards_wall, torch.full((1, 1, 1), 0.3)
    )
    torch.testing.assert_close(change, torch.full((1, 1, 3), 0.7), atol=1e-3, rtol=0)


def test_two_independent_estimates_leave_the_noise_out_of_the_loss():
    """The mean of (a - t)(b - t) over independent noisy renders is the squared bias alone; the
    mean of (x - t)^2 adds the variance, which a fit would trade accuracy for."""
    from flashtex.stage2.reconstruction import ReconstructionTerm

    term = ReconstructionTerm(
        torch.zeros(1, 8, 8, 3), canonical_cameras()[:1], None, weight=1.0, ssim_weight=0.0
    )
    g = torch.Generator().manual_seed(0)
    target, mask = torch.full((1, 8, 8, 3), 0.5), torch.ones(1, 8, 8, dtype=torch.bool)
    bias, noise = 0.1, 0.2
    pair_losses, square_losses = [], []
    for _ in range(400):
        a, b = (target + bias + noise * torch.randn(target.shape, generator=g) for _ in range(2))
        pair_losses.append(float(term._loss(0.5 * (a + b), target, mask, (a, b))))
        square_losses.append(float(term._loss(a, target, mask)))
    assert np.mean(pair_losses) == pytest.approx(bias**2, rel=0.05)
    assert np.mean(square_losses) == pytest.approx(bias**2 + noise**2, rel=0.05)
    same = target + bias
    assert float(term._loss(same, target, mask, (same, same))) == pytest.approx(bias**2)


def test_ssim_defaults_to_the_specular_s_own_and_an_explicit_weight_wins():
    """SSIM reads a Monte Carlo mean's noise as structure, so the sampled specular fits without it
    unless a weight is given; the split sum keeps 0.2."""
    from flashtex.stage2.reconstruction import ReconstructionTerm

    assert compose_recipe("cpu").ssim_weight == 0.2
    assert compose_recipe("cpu", specular="sampled").ssim_weight == 0.0
    assert compose_recipe("cpu", specular="sampled", ssim_weight=0.2).ssim_weight == 0.2
    refs, cams = torch.zeros(1, 8, 8, 3), canonical_cameras()[:1]
    assert ReconstructionTerm(refs, cams, None).ssim_weight == 0.2
    assert ReconstructionTerm(refs, cams, None, specular="sampled").ssim_weight == 0.0
    direct = ReconstructionTerm.from_config(refs, cams, None, OptimizeConfig(specular="sampled"))
    assert direct.ssim_weight == 0.0
    assert ReconstructionTerm(refs, cams, None, ssim_weight=0.5, specular="sampled").ssim_weight == 0.5
    with pytest.raises(ValueError, match="specular must be one of"):
        compose_recipe("cpu", specular="mirror")
