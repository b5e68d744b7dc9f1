"""flashtex.core.color: the sRGB transfer function (IEC 61966-2-1) for numpy and torch."""

import numpy as np
import pytest
import torch

from flashtex.core.color import linear_to_display, linear_to_srgb, linear_to_srgb_torch, srgb_to_linear

# (linear, sRGB) pairs from the IEC 61966-2-1 formulas, written out by hand.
KNOWN = [
    (0.0, 0.0),
    (0.001, 0.01292),  # linear segment: 12.92 x
    (0.0031308, 0.040449936),  # the linear-side breakpoint
    (0.0181, 0.143282871),  # 1.055 * 0.0181 ** (1 / 2.4) - 0.055
    (0.214041140, 0.5),
    (0.5, 0.735356983),
    (1.0, 1.0),
]


@pytest.mark.parametrize("linear, srgb", KNOWN)
def test_known_values_both_ways(linear, srgb):
    assert float(linear_to_srgb(np.float64(linear))) == pytest.approx(srgb, abs=2e-6)
    assert float(srgb_to_linear(np.float64(srgb))) == pytest.approx(linear, abs=2e-6)


def test_breakpoints_join_both_segments():
    # Each side of 0.0031308 (linear) and 0.04045 (sRGB) the two formulas agree to 1e-7: the curve
    # has no jump there, and the branch taken on each side is the one the standard says.
    lo, hi = np.nextafter(0.0031308, 0), np.nextafter(0.0031308, 1)
    assert linear_to_srgb(np.float64(lo)) == pytest.approx(12.92 * lo, rel=1e-12)
    assert linear_to_srgb(np.float64(hi)) == pytest.approx(1.055 * hi ** (1 / 2.4) - 0.055, rel=1e-12)
    assert abs(linear_to_srgb(np.float64(hi)) - linear_to_srgb(np.float64(lo))) < 1e-7
    lo, hi = np.nextafter(0.04045, 0), np.nextafter(0.04045, 1)
    assert srgb_to_linear(np.float64(lo)) == pytest.approx(lo / 12.92, rel=1e-12)
    assert srgb_to_linear(np.float64(hi)) == pytest.approx(((hi + 0.055) / 1.055) ** 2.4, rel=1e-12)
    assert abs(srgb_to_linear(np.float64(hi)) - srgb_to_linear(np.float64(lo))) < 1e-8


def test_round_trips_over_the_whole_range():
    x = np.linspace(0.0, 1.0, 10001)
    np.testing.assert_allclose(srgb_to_linear(linear_to_srgb(x)), x, atol=1e-12)
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(x)), x, atol=1e-12)
    # Every 8-bit code survives sRGB -> linear -> sRGB.
    codes = np.arange(256) / 255.0
    assert np.array_equal(np.round(linear_to_srgb(srgb_to_linear(codes)) * 255), np.arange(256))


def test_monotonic_and_brightening():
    x = np.linspace(0.0, 1.0, 2001)
    s = linear_to_srgb(x)
    assert np.all(np.diff(s) > 0)
    assert np.all(s[1:-1] > x[1:-1])  # encoding lifts the darks
    assert np.all(srgb_to_linear(x)[1:-1] < x[1:-1])


def test_out_of_range_is_clamped():
    x = np.array([-1.0, -1e-9, 1.0 + 1e-9, 5.0, np.inf])
    np.testing.assert_allclose(linear_to_srgb(x), [0.0, 0.0, 1.0, 1.0, 1.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(srgb_to_linear(x), [0.0, 0.0, 1.0, 1.0, 1.0], rtol=0, atol=1e-15)


def test_keeps_the_array_shape():
    x = np.random.default_rng(0).uniform(size=(2, 3, 4, 3))
    assert linear_to_srgb(x).shape == x.shape and srgb_to_linear(x).shape == x.shape


def test_torch_matches_numpy():
    x = torch.linspace(-0.5, 1.5, 4001, dtype=torch.float64)
    ref = torch.from_numpy(linear_to_srgb(x.numpy()))
    torch.testing.assert_close(linear_to_srgb_torch(x), ref, atol=1e-7, rtol=0)
    y = linear_to_srgb_torch(x.float().reshape(1, 4001, 1))
    assert y.dtype == torch.float32 and y.shape == (1, 4001, 1)


def test_torch_gradient_is_finite_and_matches_the_derivative():
    x = torch.tensor([0.0, 0.001, 0.0031308, 0.01, 0.5, 1.0, 2.0], dtype=torch.float64, requires_grad=True)
    linear_to_srgb_torch(x).sum().backward()
    assert torch.isfinite(x.grad).all()
    assert x.grad[1] == pytest.approx(12.92)
    assert x.grad[4] == pytest.approx(1.055 / 2.4 * 0.5 ** (1 / 2.4 - 1))
    assert x.grad[6] == 0  # clamped above: no gradient


def test_torch_gradcheck():
    x = torch.tensor([0.001, 0.002, 0.01, 0.2, 0.7, 0.95], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(linear_to_srgb_torch, (x,))


def test_display_is_the_clamped_transfer_after_exposure():
    x = torch.tensor([-1.0, 0.05, 0.1, 0.2, 5.0], dtype=torch.float64)
    torch.testing.assert_close(linear_to_display(x), linear_to_srgb_torch(x.clamp(0, 1)), atol=1e-7, rtol=0)
    torch.testing.assert_close(linear_to_display(x, exposure=2.0), linear_to_display(2.0 * x))
    torch.testing.assert_close(linear_to_display(x, exposure=0.0), torch.zeros(5, dtype=torch.float64))
    y = linear_to_display(torch.rand(2, 4, 5, 3))
    assert y.shape == (2, 4, 5, 3) and y.dtype == torch.float32 and bool(((y >= 0) & (y <= 1)).all())
