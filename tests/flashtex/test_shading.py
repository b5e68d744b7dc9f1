import math

import pytest
import torch

from bench.bench_shading_accuracy import ALBEDO, sphere_pixels, split_sum_errors
from flashtex.light.builtin import studio_environment
from flashtex.light.ggx import fg_lookup
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.render.cameras import rotation_y
from flashtex.render.shading import (
    perturb_normal,
    reflect,
    safe_normalize,
    shade,
    shade_condition,
    specular_energy,
)
from flashtex.render.shading_reference import brdf_ggx, shade_monte_carlo


@pytest.fixture(scope="module")
def studio() -> EnvironmentLight:
    return EnvironmentLight(studio_environment(64))


def material(count: int, metallic: float, roughness: float, dtype=torch.float32):
    albedo = torch.tensor(ALBEDO, dtype=dtype).expand(count, 3)
    return (
        albedo,
        torch.full((count, 1), metallic, dtype=dtype),
        torch.full((count, 1), roughness, dtype=dtype),
    )


# ----------------------------------------------------------------------------- split sum vs ground truth

# Relative L1 error of the split-sum sphere image against a Monte Carlo integral of brdf_ggx under
# the same 128 x 64 studio map (bench/bench_shading_accuracy.py prints the measured values; the
# Monte Carlo noise is ~0.1%). The Monte Carlo BRDF weighs the dielectric's diffuse as shade does
# (diffuse_weight="energy"), so these numbers measure the split-sum integration. "near_normal"
# covers the pixels with n.v >= 0.9, where the split-sum assumption n = v = r nearly holds: there
# the implementation must be accurate. "image" is the whole sphere: the split sum looks the
# prefiltered light up along the mirror direction with a lobe centred on it, while a rough lobe
# really sits between the mirror direction and the normal (the off-specular peak) and reaches a
# strong key light that the mirror lobe misses. That error is inherent to the split sum (the
# glTF Sample Viewer's and nvdiffrec's); for rough metals it is 15-20% of the image, and the bounds
# below only guard against regressions. Multiple scattering (lit by the irradiance, which is
# accurate) made the rough metals' errors smaller than under the single-scattering model (bounds
# 0.11-0.21 near normal, 0.27-0.36 image before).
# Measured (near_normal, image), metallic 0 | metallic 1:
#   r 0.1: 0.1%, 0.4% | 0.9%, 1.1%      r 0.3: 0.2%, 4.7% | 2.5%, 14.7%
#   r 0.5: 0.5%, 3.7% | 8.1%, 20.1%     r 0.7: 0.6%, 1.9% | 10.8%, 18.4%
#   r 1.0: 0.3%, 1.1% | 8.6%, 18.7%
#              roughness: (near_normal, image) for metallic 0, then for metallic 1
SPLIT_SUM_BOUNDS = {
    0.1: ((0.01, 0.02), (0.015, 0.02)),
    0.3: ((0.01, 0.06), (0.035, 0.17)),
    0.5: ((0.015, 0.05), (0.10, 0.23)),
    0.7: ((0.015, 0.03), (0.13, 0.21)),
    1.0: ((0.015, 0.03), (0.11, 0.21)),
}

# Against glTF's literal fresnel_mix (diffuse_weight="fresnel": the diffuse weighted by 1 - F(v.h)
# per sample), dielectrics only (a metal has no diffuse layer). The gap over the bounds above is
# the model difference of the energy split, not integration error: near normal incidence both
# give the diffuse ~0.96 (1.0 - FssEss at r = 1, where the rough lobe reflects only 1.2%, hence
# 2.6% there), at grazing angles a smooth specular layer reflects up to 60% and the energy split
# takes it from the diffuse while 1 - F(v.h) averages ~0.94 over the diffuse lobe (hence 5-6% of
# the image at r 0.1-0.3). Measured (near_normal, image):
#   r 0.1: 0.1%, 5.8%   r 0.3: 0.2%, 6.5%   r 0.5: 0.6%, 3.8%   r 0.7: 1.2%, 2.0%   r 1.0: 2.6%, 2.0%
GLTF_FRESNEL_MIX_BOUNDS = {
    0.1: (0.01, 0.07),
    0.3: (0.01, 0.075),
    0.5: (0.01, 0.045),
    0.7: (0.015, 0.025),
    1.0: (0.03, 0.025),
}


@pytest.mark.parametrize("metallic", [0.0, 1.0])
@pytest.mark.parametrize("roughness", sorted(SPLIT_SUM_BOUNDS))
def test_split_sum_matches_monte_carlo_ground_truth(studio, roughness, metallic):
    near_normal, image = SPLIT_SUM_BOUNDS[roughness][int(metallic)]
    errors = split_sum_errors(studio, roughness, metallic, grid=24, samples=4096)
    assert errors["normal"] <= near_normal, errors
    assert errors["image"] <= image, errors


@pytest.mark.parametrize("roughness", sorted(GLTF_FRESNEL_MIX_BOUNDS))
def test_split_sum_against_gltf_fresnel_mix_of_the_diffuse(studio, roughness):
    near_normal, image = GLTF_FRESNEL_MIX_BOUNDS[roughness]
    errors = split_sum_errors(studio, roughness, 0.0, grid=24, samples=4096, diffuse_weight="fresnel")
    assert errors["normal"] <= near_normal, errors
    assert errors["image"] <= image, errors


def test_monte_carlo_reference_is_deterministic_and_converged(studio):
    n, v = sphere_pixels(8)
    albedo, m, r = material(len(n), 1.0, 0.5)
    a = shade_monte_carlo(n, v, albedo, m, r, studio, samples=2048, seed=3)
    torch.testing.assert_close(a, shade_monte_carlo(n, v, albedo, m, r, studio, samples=2048, seed=3))
    b = shade_monte_carlo(n, v, albedo, m, r, studio, samples=2048, seed=4)
    assert float((a - b).abs().sum() / a.sum()) < 0.01


def test_furnace_dielectric_splits_energy_between_specular_and_diffuse():
    # Under a constant light of 1 the dielectric reflects E = FssEss + FmsEms specularly and gives
    # the diffuse layer the rest: k_c (1 - E) + E. FlashTex's shading added k_c + FssEss instead.
    light = EnvironmentLight(torch.ones(16, 32, 3))
    n, v = sphere_pixels(10)
    albedo, m, r = material(len(n), 0.0, 0.6)
    a, b = fg_lookup((n * v).sum(-1, keepdim=True), r)
    fss, fms = specular_energy(0.04, a, b)
    out = shade(n, v, albedo, m, r, light)
    torch.testing.assert_close(out, albedo * (1 - fss - fms) + fss + fms, rtol=0.011, atol=0)
    torch.testing.assert_close(shade_condition(n, v, albedo, m, r, light), albedo + fss, rtol=0.011, atol=0)
    truth = shade_monte_carlo(n, v, albedo, m, r, light, samples=1024, diffuse_weight="energy")
    assert float((out - truth).abs().sum() / truth.sum()) < 0.01
    # glTF's literal 1 - F(v.h) gives the diffuse a little more at grazing angles (2.4% here).
    gltf = shade_monte_carlo(n, v, albedo, m, r, light, samples=1024)
    assert 0.005 < float((out - gltf).abs().sum() / gltf.sum()) < 0.03


def test_furnace_white_metal_reflects_everything_at_any_roughness():
    # Multiple scattering returns what the single-scattering lobe loses between facets:
    # FssEss + FmsEms = 1 for F0 = 1 (the single-scattering albedo A + B is 0.31 at n.v = 1, r = 1).
    light = EnvironmentLight(torch.ones(16, 32, 3))
    n, v = sphere_pixels(10)
    for roughness in (0.2, 0.6, 1.0):
        white, m, r = torch.ones(len(n), 3), torch.ones(len(n), 1), torch.full((len(n), 1), roughness)
        torch.testing.assert_close(shade(n, v, white, m, r, light), torch.ones(len(n), 3), rtol=0.011, atol=0)


# ----------------------------------------------------------------------------- rotation


@pytest.mark.parametrize("angle", [90.0, -37.0])
def test_rotating_the_light_equals_rotating_the_object_the_other_way(studio, angle):
    n, v = sphere_pixels(16)
    albedo, m, r = material(len(n), 0.5, 0.4)
    turned_light = shade(n, v, albedo, m, r, studio.rotated(angle))
    rot = rotation_y(-angle)
    turned_object = shade(n @ rot.T, v @ rot.T, albedo, m, r, studio)
    # 90 degrees moves the maps by whole texels: the same numbers. Other angles re-interpolate.
    tol = 1e-4 if angle == 90.0 else 5e-3
    torch.testing.assert_close(turned_light, turned_object, rtol=tol, atol=tol)
    assert float((turned_light - shade(n, v, albedo, m, r, studio)).abs().max()) > 0.05  # it did turn


# ----------------------------------------------------------------------------- gradients


def test_shade_gradcheck_float64(studio):
    g = torch.Generator().manual_seed(0)
    n = safe_normalize(
        torch.tensor([[0.2, 0.3, 0.9], [-0.4, 0.1, 0.8], [0.1, -0.5, 0.7]], dtype=torch.float64)
    )
    v = safe_normalize(
        torch.tensor([[0.0, 0.0, 1.0], [0.1, 0.2, 1.0], [-0.2, 0.1, 1.0]], dtype=torch.float64)
    )
    albedo = torch.rand(3, 3, generator=g, dtype=torch.float64).requires_grad_()
    metallic = torch.tensor([[0.2], [0.5], [0.9]], dtype=torch.float64, requires_grad=True)
    roughness = torch.tensor([[0.25], [0.55], [0.8]], dtype=torch.float64, requires_grad=True)
    normal = n.clone().requires_grad_()

    def f(normal, albedo, metallic, roughness):
        return shade(normal, v, albedo, metallic, roughness, studio)

    assert torch.autograd.gradcheck(f, (normal, albedo, metallic, roughness), eps=1e-6, atol=1e-5, rtol=1e-3)


def test_gradients_are_finite_and_nonzero_for_pole_zero_and_back_facing_normals(studio):
    n = torch.tensor(
        [[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.3, 0.2, 0.93]], requires_grad=True
    )
    v = torch.tensor([[0.0, 0.6, 0.8], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    albedo = torch.full((4, 3), 0.5, requires_grad=True)
    metallic = torch.full((4, 1), 0.3, requires_grad=True)
    roughness = torch.full((4, 1), 0.5, requires_grad=True)
    out = shade(n, v, albedo, metallic, roughness, studio)
    assert torch.isfinite(out).all()
    out.sum().backward()
    for name, t in (("normal", n), ("albedo", albedo), ("metallic", metallic), ("roughness", roughness)):
        assert torch.isfinite(t.grad).all(), name
        assert float(t.grad[3].abs().sum()) > 0, name
    assert float(n.grad[0].abs().sum()) > 0  # straight up: finite and still informative


# ----------------------------------------------------------------------------- BRDF


def test_brdf_ggx_known_value_at_normal_incidence():
    # n = v = l: D = 1/(pi a^2), G = 1, F = F0 (v.h = 1), so the dielectric's diffuse is weighted by
    # 1 - 0.04 (glTF's fresnel_mix) and the specular by F0 = mix(0.04, k_c, k_m).
    z = torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64)
    albedo = torch.tensor([[0.5, 0.2, 0.9]], dtype=torch.float64)
    for metallic, roughness in ((0.0, 0.5), (1.0, 0.3), (0.4, 1.0)):
        m = torch.tensor([[metallic]], dtype=torch.float64)
        r = torch.tensor([[roughness]], dtype=torch.float64)
        alpha = roughness**2
        f0 = 0.04 * (1 - metallic) + albedo * metallic
        single = albedo * (1 - metallic) * 0.96 / math.pi + f0 / (4 * math.pi * alpha**2)
        torch.testing.assert_close(brdf_ggx(z, z, z, albedo, m, r, multiple_scattering=False), single)
        a, b = fg_lookup(torch.ones(1, 1, dtype=torch.float64), r)
        ms = (1 - metallic) * specular_energy(0.04, a, b)[1] * (1 - albedo) + metallic * specular_energy(
            albedo, a, b
        )[1]
        torch.testing.assert_close(brdf_ggx(z, z, z, albedo, m, r), single + ms / math.pi)


def test_brdf_ggx_is_reciprocal_and_zero_below_the_horizon():
    g = torch.Generator().manual_seed(1)
    n = torch.tensor([[0.0, 0.0, 1.0]]).expand(100, 3)
    v = safe_normalize(
        torch.randn(100, 3, generator=g) * torch.tensor([1.0, 1.0, 0.0]) + torch.tensor([0, 0, 1.0])
    )
    l_dir = safe_normalize(
        torch.randn(100, 3, generator=g) * torch.tensor([1.0, 1.0, 0.0]) + torch.tensor([0, 0, 0.7])
    )
    albedo, m, r = material(100, 0.5, 0.45)
    # glTF's single-scattering BRDF is reciprocal (1 - F(v.h) is symmetric); the multiple-scattering
    # lobe and the "energy" diffuse weight depend on v alone.
    ss = dict(multiple_scattering=False)
    torch.testing.assert_close(
        brdf_ggx(n, v, l_dir, albedo, m, r, **ss), brdf_ggx(n, l_dir, v, albedo, m, r, **ss)
    )
    below = l_dir * torch.tensor([1.0, 1.0, -1.0])
    assert float(brdf_ggx(n, v, below, albedo, m, r).abs().max()) == 0.0
    with pytest.raises(
        ValueError, match=r"diffuse_weight must be one of \['fresnel', 'energy'\]. Got 'half'"
    ):
        brdf_ggx(n, v, l_dir, albedo, m, r, diffuse_weight="half")


def test_shade_condition_is_flashtex_shading_and_shade_is_darker_for_white_dielectrics(studio):
    # shade_condition keeps FlashTex's formula: diffuse(n) k_c (1 - k_m) + specular (F0 A + B).
    n, v = sphere_pixels(12)
    white = torch.ones(len(n), 3)
    m, r = torch.zeros(len(n), 1), torch.full((len(n), 1), 0.5)
    a, b = fg_lookup((n * v).sum(-1, keepdim=True), r)
    refl = 2 * (n * v).sum(-1, keepdim=True) * n - v
    old = studio.diffuse(n) + studio.specular(refl, r) * (0.04 * a + b)
    assert torch.equal(shade_condition(n, v, white, m, r, studio), old)
    # glTF's energy split takes the Fresnel share from the diffuse: 6% darker on average here
    # (bench/bench_shading_accuracy.py --brightness: 0.940 at r 0.5).
    ratio = float((shade(n, v, white, m, r, studio) / old).mean())
    assert 0.92 < ratio < 0.96


# ----------------------------------------------------------------------------- helpers


def test_reflect_and_safe_normalize():
    n = torch.tensor([0.0, 0.0, 1.0])
    v = torch.tensor([1.0, 0.0, 1.0]) / math.sqrt(2)
    torch.testing.assert_close(reflect(-v, n), torch.tensor([-1.0, 0.0, 1.0]) / math.sqrt(2))
    x = torch.tensor([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0]], requires_grad=True)
    y = safe_normalize(x)
    torch.testing.assert_close(y, torch.tensor([[0.6, 0.8, 0.0], [0.0, 0.0, 0.0]]))
    y.sum().backward()
    assert torch.isfinite(x.grad).all()


def test_perturb_normal_follows_the_gltf_tangent_frame():
    # The frame of flashtex.mesh.tangents on a quad facing +Z: T = +X (along +u), B = cross(N, T) w.
    n = torch.tensor([[0.0, 0.0, 1.0]]).expand(4, 3)
    tangent = torch.tensor([[1.0, 0.0, 0.0, 1.0]] * 3 + [[1.0, 0.0, 0.0, -1.0]])
    ts = torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    expected = torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    torch.testing.assert_close(perturb_normal(n, tangent, ts), expected)
    tilted = perturb_normal(n[:1], tangent[:1], torch.tensor([[0.3, 0.4, 0.8]]))
    torch.testing.assert_close(tilted, safe_normalize(torch.tensor([[0.3, 0.4, 0.8]])))
    zero = torch.zeros(1, 3, requires_grad=True)
    out = perturb_normal(zero, torch.zeros(1, 4), torch.tensor([[0.0, 0.0, 1.0]]))
    out.sum().backward()
    assert float(out.detach().abs().sum()) == 0.0 and torch.isfinite(zero.grad).all()


def test_shade_broadcasts_image_batches(studio):
    n = torch.tensor([0.0, 0.0, 1.0]).expand(2, 4, 5, 3)
    out = shade(n, n, torch.rand(2, 4, 5, 3), torch.zeros(1, 1, 1, 1), torch.full((2, 4, 5, 1), 0.5), studio)
    assert out.shape == (2, 4, 5, 3) and out.dtype == torch.float32


def test_shade_input_errors(studio):
    n = torch.zeros(4, 3)
    one = torch.zeros(4, 1)
    with pytest.raises(ValueError, match=r"albedo must have shape \(\.\.\., 3\). Got \(4, 4\)"):
        shade(n, n, torch.zeros(4, 4), one, one, studio)
    with pytest.raises(ValueError, match=r"leading dimensions must broadcast. Got .*metallic \(5, 1\)"):
        shade(n, n, n, torch.zeros(5, 1), one, studio)
    with pytest.raises(TypeError, match="roughness must be a torch.Tensor. Got float"):
        shade(n, n, n, one, 0.5, studio)


def test_shading_made_in_inference_mode_first_still_trains():
    # ComfyUI renders (inference mode) before it optimises: cached tables must not become
    # inference tensors that autograd then refuses.
    from flashtex.light.ggx import _fg_table, _fg_texture

    _fg_table.cache_clear()
    _fg_texture.cache_clear()
    light = EnvironmentLight(torch.ones(16, 32, 3))
    n = torch.tensor([[0.0, 0.0, 1.0]])
    with torch.inference_mode():
        shade(n, n, torch.ones(1, 3), torch.zeros(1, 1), torch.ones(1, 1) * 0.5, light)
    rough = torch.full((1, 1), 0.5, requires_grad=True)
    shade(n, n, torch.ones(1, 3), torch.zeros(1, 1), rough, light).sum().backward()
    assert rough.grad is not None
