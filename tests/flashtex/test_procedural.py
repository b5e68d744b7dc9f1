"""flashtex.texture.procedural.ProceduralField: closed-form material fields with known values."""

import math

import pytest
import torch

from flashtex.texture.procedural import PATTERNS, ProceduralField

ATOL = dict(atol=1e-6, rtol=0)


@pytest.mark.parametrize("pattern", PATTERNS)
def test_shapes_dtype_and_ranges(pattern):
    pts = torch.rand(500, 3, generator=torch.Generator().manual_seed(0)) * 4 - 2
    out = ProceduralField(pattern, frequency=3.0, roughness=0.3, metallic=0.7, bump=0.5)(pts.double())
    assert set(out) == {"albedo", "roughness", "metallic", "normal"}
    for key, channels in {"albedo": 3, "roughness": 1, "metallic": 1, "normal": 3}.items():
        assert out[key].shape == (500, channels) and out[key].dtype == torch.float32, key
    for key in ("albedo", "roughness", "metallic"):
        assert 0 <= float(out[key].min()) and float(out[key].max()) <= 1, key
    torch.testing.assert_close(out["normal"].norm(dim=1), torch.ones(500), **ATOL)
    assert bool((out["normal"][:, 2] > 0).all())  # tilted, never flipped away from the surface
    torch.testing.assert_close(out["roughness"], torch.full((500, 1), 0.3), **ATOL)


def test_position_albedo_is_half_plus_half_p_clamped():
    pts = torch.tensor([[0.0, 0.0, 0.0], [1.0, -1.0, 0.5], [3.0, -2.0, -0.2]])
    expected = torch.tensor([[0.5, 0.5, 0.5], [1.0, 0.0, 0.75], [1.0, 0.0, 0.4]])
    out = ProceduralField("position", metallic=0.25)(pts)
    torch.testing.assert_close(out["albedo"], expected, **ATOL)
    torch.testing.assert_close(out["metallic"], torch.full((3, 1), 0.25), **ATOL)


def test_checker_cells_alternate_with_two_colours():
    f = ProceduralField("checker", frequency=2.0, metallic=0.6)
    # Cell size 1/2: (0.25, 0.25, 0.25) is in cell (0, 0, 0); one step along any axis flips it,
    # two steps flip it back; negative coordinates keep alternating across 0.
    pts = torch.tensor(
        [[0.25, 0.25, 0.25], [0.75, 0.25, 0.25], [0.25, 0.75, 0.25], [0.75, 0.75, 0.25], [-0.25, 0.25, 0.25]]
    )
    out = f(pts)
    light, dark = torch.tensor([0.9, 0.9, 0.8]), torch.tensor([0.8, 0.1, 0.1])
    torch.testing.assert_close(out["albedo"], torch.stack([light, dark, dark, light, dark]), **ATOL)
    torch.testing.assert_close(out["metallic"][:, 0], torch.tensor([0.0, 0.6, 0.6, 0.0, 0.6]), **ATOL)


def test_checker_cell_size_is_one_over_frequency():
    x = (torch.arange(40) + 0.5) / 40  # 40 points across [0, 1]
    pts = torch.stack([x, torch.full_like(x, 0.01), torch.full_like(x, 0.01)], 1)
    changes = (ProceduralField("checker", frequency=4.0)(pts)["albedo"].diff(dim=0).abs().sum(1) > 0).sum()
    assert int(changes) == 3  # 4 cells across a unit length


def test_stripes_vary_as_a_sine_of_y_only():
    f = ProceduralField("stripes", frequency=2.0)
    # y = 0: band 1/2; y = 1/8 (a quarter period): band 1, the blue colour; y = 3/8: band 0, orange.
    pts = torch.tensor([[0.0, 0.0, 0.0], [0.3, 0.125, -0.7], [-0.9, 0.375, 0.2]])
    expected = torch.tensor([[0.55, 0.55, 0.5], [0.2, 0.4, 0.8], [0.9, 0.7, 0.2]])
    torch.testing.assert_close(f(pts)["albedo"], expected, **ATOL)


def test_no_bump_is_the_flat_normal():
    out = ProceduralField("checker")(torch.rand(20, 3))
    torch.testing.assert_close(out["normal"], torch.tensor([[0.0, 0.0, 1.0]]).expand(20, 3), **ATOL)


def test_bump_tilts_the_normal_along_x_as_a_sine():
    f = ProceduralField("position", frequency=1.0, bump=0.5)
    pts = torch.tensor([[0.25, 0.3, 0.1], [0.75, 0.0, 0.0], [0.0, 0.9, 0.9]])
    s = 1 / math.sqrt(1.25)
    expected = torch.tensor([[0.5 * s, 0.0, s], [-0.5 * s, 0.0, s], [0.0, 0.0, 1.0]])
    torch.testing.assert_close(f(pts)["normal"], expected, **ATOL)


def test_empty_input_gives_empty_maps():
    out = ProceduralField("stripes")(torch.zeros(0, 3))
    assert out["albedo"].shape == (0, 3) and out["roughness"].shape == (0, 1)


def test_follows_the_input_device():
    out = ProceduralField("checker")(torch.zeros(4, 3, device="meta"))
    assert all(v.device.type == "meta" for v in out.values())


def test_deterministic():
    pts = torch.rand(64, 3)
    a, b = ProceduralField("stripes", bump=0.3)(pts), ProceduralField("stripes", bump=0.3)(pts)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_unknown_pattern_names_the_choices():
    choices = r"\['position', 'checker', 'stripes'\]"
    with pytest.raises(ValueError, match=f"pattern must be one of {choices}. Got 'noise'"):
        ProceduralField("noise")


@pytest.mark.parametrize("frequency", [0.0, -1.0, float("nan")])
def test_frequency_must_be_positive(frequency):
    with pytest.raises(ValueError, match=f"frequency must be > 0. Got {frequency}"):
        ProceduralField("checker", frequency=frequency)
