import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from flashtex.light.builtin import load_environment, outdoor_environment, studio_environment
from flashtex.light.ggx import fg_lookup, fg_table, ggx_d
from flashtex.light.latlong import (
    dir_to_latlong_uv,
    latlong_solid_angle,
    latlong_to_dir,
    latlong_uv_to_dir,
)
from flashtex.light.prefiltered import SPECULAR_ROUGHNESS, EnvironmentLight
from flashtex.render.cameras import rotation_y
from flashtex.render.shading import shade, shade_condition
from flashtex.render.shading_reference import brdf_ggx


def unit(*rows) -> torch.Tensor:
    t = torch.tensor(rows, dtype=torch.float32)
    return t / t.norm(dim=-1, keepdim=True)


def random_dirs(count: int, seed: int = 0, dtype=torch.float32) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    d = torch.randn(count, 3, generator=g, dtype=torch.float64)
    return (d / d.norm(dim=-1, keepdim=True)).to(dtype)


@pytest.fixture(scope="module")
def studio() -> EnvironmentLight:
    return EnvironmentLight(studio_environment(64))


# ----------------------------------------------------------------------------- lat-long mapping


def test_texel_centres_round_trip_through_uv():
    h, w = 6, 12
    uv = dir_to_latlong_uv(latlong_to_dir(h, w, dtype=torch.float64))
    expected_u = (torch.arange(w, dtype=torch.float64) + 0.5) / w
    expected_v = (torch.arange(h, dtype=torch.float64) + 0.5) / h
    torch.testing.assert_close(uv[..., 0], expected_u.expand(h, w))
    torch.testing.assert_close(uv[..., 1], expected_v[:, None].expand(h, w))


def test_random_directions_round_trip():
    d = random_dirs(1000, dtype=torch.float64)
    back = latlong_uv_to_dir(dir_to_latlong_uv(d))
    torch.testing.assert_close(back, d, atol=1e-12, rtol=0)


def three_equirect_uv(d: torch.Tensor) -> torch.Tensor:
    """three.js's ``equirectUv`` (src/renderers/shaders/ShaderChunk/common.glsl.js), written out:
    ``u = atan(d.z, d.x) / (2 pi) + 0.5``, ``v = asin(d.y) / pi + 0.5`` with v = 0 the bottom row;
    here flipped to this library's v = 0 top row."""
    u = torch.atan2(d[..., 2], d[..., 0]) / (2 * math.pi) + 0.5
    v = torch.asin(d[..., 1].clamp(-1, 1)) / math.pi + 0.5
    return torch.stack([u, 1.0 - v], dim=-1)


def test_texel_directions_follow_three_js_equirect_uv_both_ways():
    g = torch.Generator().manual_seed(0)
    d = F.normalize(torch.randn(2000, 3, generator=g, dtype=torch.float64), dim=-1)
    d = d[d[:, :2].abs().sum(-1) > 1e-3]  # away from the seam at -X, where u wraps 0 <-> 1
    d = d[(d[:, 2].abs() > 1e-3) | (d[:, 0] > 0)]
    torch.testing.assert_close(dir_to_latlong_uv(d), three_equirect_uv(d), atol=1e-9, rtol=0)
    uv = torch.rand(2000, 2, generator=g, dtype=torch.float64) * 0.98 + 0.01
    torch.testing.assert_close(three_equirect_uv(latlong_uv_to_dir(uv)), uv, atol=1e-9, rtol=0)


def test_image_centre_is_plus_x_u_three_quarters_is_plus_z_row_zero_is_up():
    uv = dir_to_latlong_uv(unit([1, 0, 0], [0, 0, 1], [0, 0, -1], [0, 1, 0], [0, -1, 0], [-1, 0, 0]))
    expected = torch.tensor([[0.5, 0.5], [0.75, 0.5], [0.25, 0.5], [0.5, 0.0], [0.5, 1.0], [1.0, 0.5]])
    torch.testing.assert_close(uv, expected)
    d = latlong_to_dir(64, 128)
    assert d[0, :, 1].min() > 0.99  # row 0 looks straight up
    assert d[-1, :, 1].max() < -0.99
    torch.testing.assert_close(
        d[31:33, 63:65].mean(dim=(0, 1)), torch.tensor([1.0, 0.0, 0.0]), atol=1e-3, rtol=0
    )


def test_a_bright_centre_texel_is_seen_towards_plus_x():
    image = torch.zeros(16, 32, 3)
    image[7:9, 15:17] = 1.0
    light = EnvironmentLight(image)
    seen = light.radiance(unit([1, 0, 0], [-1, 0, 0], [0, 0, -1], [0, 0, 1]))
    torch.testing.assert_close(seen[:, 0], torch.tensor([1.0, 0.0, 0.0, 0.0]))


def test_a_blender_hdri_with_one_bright_spot_at_plus_x_lights_the_plus_x_side_of_a_sphere():
    # Blender's equirectangular layout: the spot at the image centre is Blender's (and glTF's) +X.
    image = torch.full((64, 128, 3), 0.01)
    image[30:34, 62:66] = 500.0
    light = EnvironmentLight(image)
    normals = unit([1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1], [0, 1, 0])
    rgb = shade(normals, normals, torch.ones(5, 3), torch.zeros(5, 1), torch.ones(5, 1), light)[:, 0]
    lit, dark = float(rgb[0]), float(rgb[1:].max())
    assert lit > 20 * dark, rgb


@pytest.mark.parametrize("h", [1, 7, 64])
def test_solid_angles_sum_to_4pi(h):
    omega = latlong_solid_angle(h, 2 * h, dtype=torch.float64)
    assert omega.shape == (h, 2 * h)
    assert float(omega.sum()) == pytest.approx(4 * math.pi, rel=1e-12)
    if h == 1:
        return
    # ~ sin(theta) dtheta dphi at the texel centres.
    theta = (torch.arange(h, dtype=torch.float64) + 0.5) * math.pi / h
    approx = torch.sin(theta) * (math.pi / h) * (2 * math.pi / (2 * h))
    torch.testing.assert_close(omega[:, 0], approx, rtol=0.03, atol=0)


def test_direction_gradients_are_finite_at_the_poles_and_for_zero_vectors(studio):
    d = torch.tensor(
        [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 0.0], [0.3, 0.4, -0.5]], requires_grad=True
    )
    total = (
        dir_to_latlong_uv(d).sum()
        + studio.radiance(d).sum()
        + studio.diffuse(d).sum()
        + studio.specular(d, torch.full((4, 1), 0.4)).sum()
    )
    total.backward()
    assert torch.isfinite(d.grad).all()
    assert d.grad[3].abs().sum() > 0


# ----------------------------------------------------------------------------- the light


def test_constant_environment_is_constant_everywhere():
    c = torch.tensor([0.2, 0.5, 1.3])
    light = EnvironmentLight(c.expand(32, 64, 3).clone())
    d = random_dirs(500)
    rough = torch.rand(500, 1, generator=torch.Generator().manual_seed(1))
    torch.testing.assert_close(light.radiance(d), c.expand(500, 3), rtol=1e-5, atol=0)
    torch.testing.assert_close(light.diffuse(d), c.expand(500, 3), rtol=0.01, atol=0)
    torch.testing.assert_close(light.specular(d, rough), c.expand(500, 3), rtol=0.01, atol=0)
    for r in (0.0, *SPECULAR_ROUGHNESS, 1.0):
        torch.testing.assert_close(light.specular(d, r), c.expand(500, 3), rtol=0.01, atol=0)


def exact_prefilter(env: torch.Tensor, dirs: torch.Tensor, roughness: float) -> torch.Tensor:
    """Independent reference: the split-sum first factor by a plain sum over every texel."""
    h, w = env.shape[:2]
    s = latlong_to_dir(h, w, dtype=torch.float64).reshape(-1, 3)
    omega = latlong_solid_angle(h, w, dtype=torch.float64).reshape(-1)
    o = dirs.double()
    half = o[:, None] + s[None]
    cos_h = (half / half.norm(dim=-1, keepdim=True) * o[:, None]).sum(-1)
    weight = ggx_d(cos_h, roughness**2) * (o @ s.T).clamp(min=0) * omega
    return ((weight @ env.reshape(-1, 3).double()) / weight.sum(1, keepdim=True)).float()


@pytest.mark.parametrize("roughness", [0.35, 0.6, 1.0])
def test_specular_matches_a_brute_force_prefilter(roughness):
    env = studio_environment(32)
    light = EnvironmentLight(env)
    d = random_dirs(300, seed=2)
    ref = exact_prefilter(env, d, roughness)
    got = light.specular(d, roughness)
    assert float((got - ref).abs().sum() / ref.sum()) < 0.015


def test_specular_levels_match_the_brute_force_prefilter_exactly_at_the_knots():
    env = studio_environment(64)
    light = EnvironmentLight(env)
    d = random_dirs(200, seed=3)
    for r in SPECULAR_ROUGHNESS[4:]:  # lobes wide enough for a sum over 128 x 64 texels
        ref = exact_prefilter(env, d, r)
        assert float((light.specular(d, r) - ref).abs().sum() / ref.sum()) < 0.005, r


def test_diffuse_matches_a_brute_force_cosine_integral():
    env = outdoor_environment(64)  # a small bright sun: the hardest case for a coarse map
    light = EnvironmentLight(env)
    n = random_dirs(300, seed=4).double()
    s = latlong_to_dir(64, 128, dtype=torch.float64).reshape(-1, 3)
    omega = latlong_solid_angle(64, 128, dtype=torch.float64).reshape(-1)
    ref = ((n @ s.T).clamp(min=0) * omega) @ env.reshape(-1, 3).double() / math.pi
    got = light.diffuse(n.float()).double()
    assert float((got - ref).abs().sum() / ref.sum()) < 0.005


def test_intensity_scaled_and_shared_data(studio):
    d = random_dirs(50)
    brighter = studio.scaled(2.5)
    assert brighter._specular is studio._specular  # shared, not prefiltered again
    torch.testing.assert_close(brighter.radiance(d), 2.5 * studio.radiance(d))
    torch.testing.assert_close(brighter.diffuse(d), 2.5 * studio.diffuse(d))
    torch.testing.assert_close(brighter.specular(d, 0.3), 2.5 * studio.specular(d, 0.3))
    assert brighter.scaled(2.0).intensity == 5.0
    same = EnvironmentLight(studio.latlong.clone(), intensity=2.5)
    torch.testing.assert_close(same.diffuse(d), brighter.diffuse(d))


@pytest.mark.parametrize("angle", [90.0, -37.0, 400.0])
def test_rotation_turns_the_map_about_plus_y_like_rotation_y(studio, angle):
    d = random_dirs(300, seed=5)
    turned = studio.rotated(angle)
    assert turned._radiance is studio._radiance
    back = d @ rotation_y(-angle).T  # rotation_y(-a) @ d for each row
    torch.testing.assert_close(turned.radiance(d), studio.radiance(back), atol=1e-4, rtol=1e-4)
    # Diffuse and specular maps are smooth: rotating them equals prefiltering the rotated map.
    torch.testing.assert_close(turned.diffuse(d), studio.diffuse(back), atol=2e-3, rtol=2e-3)
    r = torch.full((300, 1), 0.5)
    torch.testing.assert_close(turned.specular(d, r), studio.specular(back, r), atol=2e-3, rtol=2e-3)


def test_rotation_adds_up_and_matches_the_constructor(studio):
    d = random_dirs(50, seed=6)
    a = studio.rotated(30.0).rotated(60.0)
    assert a.rotation_deg == 90.0
    b = EnvironmentLight(studio.latlong.clone(), rotation_deg=90.0)
    torch.testing.assert_close(a.diffuse(d), b.diffuse(d))
    # +90 degrees brings what was at +Z to +X (as rotation_y(90) maps +Z to +X).
    torch.testing.assert_close(a.radiance(unit([1, 0, 0])), studio.radiance(unit([0, 0, 1])))


def test_lookups_broadcast_and_keep_shapes(studio):
    d = random_dirs(24).reshape(2, 3, 4, 3)
    assert studio.radiance(d).shape == (2, 3, 4, 3)
    assert studio.diffuse(d).shape == (2, 3, 4, 3)
    assert studio.specular(d, torch.full((1, 1, 1, 1), 0.5)).shape == (2, 3, 4, 3)
    assert studio.specular(d[:1, :1, :1], torch.rand(2, 3, 4, 1)).shape == (2, 3, 4, 3)
    assert studio.specular(d, 0.5).dtype == torch.float32


def test_construction_errors():
    with pytest.raises(TypeError, match="latlong must be a floating-point torch.Tensor. Got ndarray"):
        EnvironmentLight(np.zeros((8, 16, 3)))
    with pytest.raises(ValueError, match=r"latlong must have shape \(H, 2H, 3\).*Got \(8, 8, 3\)"):
        EnvironmentLight(torch.zeros(8, 8, 3))
    with pytest.raises(ValueError, match="NaN or infinite"):
        EnvironmentLight(torch.full((8, 16, 3), float("nan")))
    with pytest.raises(ValueError, match="negative radiance"):
        EnvironmentLight(-torch.ones(8, 16, 3))
    with pytest.raises(ValueError, match="intensity must be >= 0.0. Got -1"):
        EnvironmentLight(torch.ones(8, 16, 3), intensity=-1.0)
    with pytest.raises(ValueError, match="rotation_deg must be a finite number. Got inf"):
        EnvironmentLight(torch.ones(8, 16, 3), rotation_deg=float("inf"))


def test_lookup_errors(studio):
    with pytest.raises(ValueError, match=r"dirs must have shape \(\.\.\., 3\). Got \(5, 2\)"):
        studio.radiance(torch.zeros(5, 2))
    with pytest.raises(ValueError, match=r"roughness must have shape \(\.\.\., 1\). Got \(5, 3\)"):
        studio.specular(torch.zeros(5, 3), torch.zeros(5, 3))
    with pytest.raises(ValueError, match="normals is on meta but the light is on cpu; move one with .to"):
        studio.diffuse(torch.zeros(5, 3, device="meta"))


# ----------------------------------------------------------------------------- FG table


def test_fg_table_shape_range_and_energy():
    table = fg_table()
    assert table.shape == (32, 32, 2) and table.dtype == torch.float32
    assert fg_table() is table  # computed once
    assert bool((table >= 0).all())
    assert float(table.sum(-1).max()) <= 1.0 + 1e-6  # directional albedo at F0 = 1 never exceeds 1
    a, b = table[-1, 0]  # n.v = 1, smooth: F = F0 exactly
    assert float(a) == pytest.approx(1.0, abs=1e-3) and float(b) == pytest.approx(0.0, abs=1e-3)
    assert fg_table(8).shape == (8, 8, 2)
    with pytest.raises(ValueError, match=r"size must be in \[2, 256\]. Got 1"):
        fg_table(1)


def test_fg_lookup_interpolates_the_table():
    table = fg_table()
    i, j = torch.meshgrid(torch.arange(32), torch.arange(32), indexing="ij")
    a, b = fg_lookup((i / 31.0).reshape(-1, 1), (j / 31.0).reshape(-1, 1))
    torch.testing.assert_close(torch.cat([a, b], -1), table.reshape(-1, 2), atol=1e-6, rtol=0)
    mid_a, _ = fg_lookup(torch.tensor([[0.5 / 31]]), torch.tensor([[10 / 31]]))
    assert float(mid_a) == pytest.approx(float(table[0:2, 10, 0].mean()), abs=1e-6)


def directional_albedo_mc(n_dot_v: float, roughness: float, count: int = 400_000) -> float:
    """Independent of the table's sampling: uniform hemisphere samples of brdf_ggx (metal, white)."""
    g = torch.Generator().manual_seed(7)
    u = torch.rand(count, 2, generator=g, dtype=torch.float64)
    z, phi = u[:, 0], 2 * math.pi * u[:, 1]
    s = torch.sqrt(1 - z * z)
    l_dir = torch.stack([s * torch.cos(phi), s * torch.sin(phi), z], -1)
    n = torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64)
    v = torch.tensor([[math.sqrt(1 - n_dot_v**2), 0.0, n_dot_v]], dtype=torch.float64)
    one = torch.ones(1, 1, dtype=torch.float64)
    f = brdf_ggx(
        n, v, l_dir, torch.ones(1, 3, dtype=torch.float64), one, one * roughness, multiple_scattering=False
    )
    return float((f[:, 0] * z).mean() * 2 * math.pi)


@pytest.mark.parametrize("n_dot_v, roughness", [(1.0, 0.5), (0.5, 0.7), (0.2, 1.0), (0.8, 0.3)])
def test_white_furnace_split_sum_equals_the_directional_albedo(n_dot_v, roughness):
    # FlashTex's single-scattering shading of a white metal in a white furnace is the directional
    # albedo A + B; glTF's shade adds the multiply-scattered rest, 1 - (A + B), and reflects all.
    light = EnvironmentLight(torch.ones(16, 32, 3))
    n = torch.tensor([[0.0, 0.0, 1.0]])
    v = torch.tensor([[math.sqrt(1 - n_dot_v**2), 0.0, n_dot_v]])
    single = shade_condition(n, v, torch.ones(1, 3), torch.ones(1, 1), torch.full((1, 1), roughness), light)
    a, b = fg_lookup(torch.tensor([[n_dot_v]]), torch.tensor([[roughness]]))
    torch.testing.assert_close(single, (a + b).expand(1, 3), rtol=0.01, atol=0)
    assert float(single[0, 0]) == pytest.approx(directional_albedo_mc(n_dot_v, roughness), rel=0.01)
    split = shade(n, v, torch.ones(1, 3), torch.ones(1, 1), torch.full((1, 1), roughness), light)
    torch.testing.assert_close(split, torch.ones(1, 3), rtol=0.01, atol=0)


# ----------------------------------------------------------------------------- procedural maps


@pytest.mark.parametrize("make", [studio_environment, outdoor_environment])
def test_procedural_maps_are_finite_hdr(make):
    env = make(32)
    assert env.shape == (32, 64, 3) and env.dtype == torch.float32
    assert bool(torch.isfinite(env).all()) and float(env.min()) >= 0.0
    with pytest.raises(ValueError, match="height must be an int in"):
        make(4)


def white_sphere(light: EnvironmentLight) -> torch.Tensor:
    t = torch.linspace(-1, 1, 48)
    y, x = torch.meshgrid(-t, t, indexing="ij")
    inside = x * x + y * y < 1
    x, y = x[inside], y[inside]
    n = torch.stack([x, y, torch.sqrt((1 - x * x - y * y).clamp(min=0))], -1)
    return light.diffuse(n).mean(-1), n


@pytest.mark.parametrize(
    "make, mean_range", [(studio_environment, (0.5, 0.7)), (outdoor_environment, (0.35, 0.55))]
)
def test_a_white_lambert_sphere_renders_in_a_sensible_range(make, mean_range):
    for height in (16, 128):  # the same at any resolution: the lights keep their energy
        shade_values, n = white_sphere(EnvironmentLight(make(height)))
        assert mean_range[0] < float(shade_values.mean()) < mean_range[1]
        assert 0.8 < float(shade_values.max()) < 0.95
        brightest = n[shade_values.argmax()]
        assert brightest[0] > 0.1 and brightest[1] > 0.1  # lit from the upper right


def test_studio_key_light_is_front_upper_right():
    env = studio_environment(64)
    d = latlong_to_dir(64, 128)
    peak = d.reshape(-1, 3)[env.sum(-1).argmax()]
    assert peak[0] > 0.3 and peak[1] > 0.3 and peak[2] > 0.3


def test_outdoor_has_a_sun_blue_sky_and_brown_ground():
    env = outdoor_environment(128)
    d = latlong_to_dir(128, 256)
    sun = d.reshape(-1, 3)[env.sum(-1).argmax()]
    torch.testing.assert_close(sun, unit([1, 2, 1])[0], atol=0.03, rtol=0)
    assert float(env.max()) > 100  # a real sun, far brighter than the sky
    sky = env[10, 64]  # high up, away from the sun
    ground = env[110, 64]
    assert sky[2] > sky[1] > sky[0]
    assert ground[0] > ground[1] > ground[2] and ground.sum() < sky.sum()


# ----------------------------------------------------------------------------- files


def write_image(path, pixels: np.ndarray, fmt) -> None:
    import OpenImageIO as oiio

    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], fmt))
    out.write_image(pixels)
    out.close()


def test_load_exr_and_hdr(tmp_path):
    import OpenImageIO as oiio

    rng = np.random.default_rng(0)
    pixels = (rng.random((4, 8, 3)) * 20).astype(np.float32)
    write_image(tmp_path / "a.exr", pixels, oiio.FLOAT)
    write_image(tmp_path / "a.hdr", pixels, oiio.FLOAT)
    exr = load_environment(tmp_path / "a.exr")
    assert exr.shape == (4, 8, 3) and exr.dtype == torch.float32
    np.testing.assert_allclose(exr.numpy(), pixels, rtol=1e-6)
    hdr = load_environment(str(tmp_path / "a.hdr"))
    # RGBE: 8 bits of mantissa per channel under an exponent shared by the pixel's channels.
    assert (np.abs(hdr.numpy() - pixels) <= 0.01 * pixels.max(axis=-1, keepdims=True)).all()
    EnvironmentLight(hdr)


def test_load_png_converts_srgb_to_linear_and_grey_to_rgb(tmp_path):
    import OpenImageIO as oiio

    pixels = np.full((2, 4, 1), 188, dtype=np.uint8)  # sRGB 188/255 = 0.737 -> linear ~0.5
    write_image(tmp_path / "grey.png", pixels, oiio.UINT8)
    env = load_environment(tmp_path / "grey.png")
    assert env.shape == (2, 4, 3)
    np.testing.assert_allclose(env.numpy(), 0.5029, atol=1e-3)


def test_load_clamps_negative_values(tmp_path):
    import OpenImageIO as oiio

    pixels = np.full((2, 4, 3), -0.01, dtype=np.float32)
    pixels[0, 0] = 2.0
    write_image(tmp_path / "neg.exr", pixels, oiio.FLOAT)
    env = load_environment(tmp_path / "neg.exr")
    assert float(env.min()) == 0.0 and float(env.max()) == 2.0


def test_load_refusals_say_what_is_wrong(tmp_path):
    import OpenImageIO as oiio

    write_image(tmp_path / "square.exr", np.ones((16, 16, 3), np.float32), oiio.FLOAT)
    with pytest.raises(ValueError, match=r"width = 2 x height. Got 16 x 16"):
        load_environment(tmp_path / "square.exr")
    (tmp_path / "notes.txt").write_text("not an image")
    with pytest.raises(ValueError, match=r"cannot read environment map .*notes.txt"):
        load_environment(tmp_path / "notes.txt")
    with pytest.raises(ValueError, match="does not exist or is not a file"):
        load_environment(tmp_path / "missing.hdr")
    bad = np.ones((4, 8, 3), np.float32)
    bad[1, 2, 0] = np.nan
    bad[3, 3, 1] = np.inf
    write_image(tmp_path / "nan.exr", bad, oiio.FLOAT)
    with pytest.raises(ValueError, match="has 2 pixels with NaN or infinite values; fix them"):
        load_environment(tmp_path / "nan.exr")


def test_doctests():
    import doctest

    import flashtex.light.builtin
    import flashtex.light.ggx
    import flashtex.light.latlong
    import flashtex.light.prefiltered

    for module in (
        flashtex.light.latlong,
        flashtex.light.ggx,
        flashtex.light.prefiltered,
        flashtex.light.builtin,
    ):
        assert doctest.testmod(module).failed == 0, module.__name__


def test_default_light_is_built_once_and_equals_a_fresh_studio_light():
    from flashtex.light.builtin import default_light

    light = default_light()
    assert default_light() is light
    assert light.device == torch.device("cpu")
    fresh = EnvironmentLight(studio_environment())
    assert (light.intensity, light.rotation_deg) == (fresh.intensity, fresh.rotation_deg)
    for name in ("_radiance", "_irradiance", "_specular"):
        assert torch.equal(getattr(light, name), getattr(fresh, name)), name
    # Moving, turning or scaling it gives new lights; the cached one stays as it was.
    assert light.to("cpu") is not light and light.rotated(30.0).rotation_deg == 30.0
    assert light.rotation_deg == 0.0 and light.scaled(2.0) is not light and light.intensity == 1.0


def test_default_light_made_in_inference_mode_still_trains():
    from flashtex.light.builtin import default_light

    default_light.cache_clear()
    with torch.inference_mode():
        default_light()
    normals = torch.tensor([[0.0, 1.0, 0.0]], requires_grad=True)
    default_light().diffuse(normals).sum().backward()
    assert normals.grad is not None and bool(torch.isfinite(normals.grad).all())
