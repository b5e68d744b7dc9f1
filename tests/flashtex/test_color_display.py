import doctest

import numpy as np
import torch

import flashtex.core.color
from flashtex.core.color import linear_to_display, linear_to_srgb


def test_doctests():
    assert doctest.testmod(flashtex.core.color).failed == 0


def test_black_and_white_are_fixed_points():
    out = linear_to_display(torch.tensor([0.0, 1.0], dtype=torch.float64))
    torch.testing.assert_close(out, torch.tensor([0.0, 1.0], dtype=torch.float64))


def test_both_branches_meet_at_the_linear_segment_boundary():
    edge = 0.0031308
    below, at, above = linear_to_display(torch.tensor([edge - 1e-9, edge, edge + 1e-9], dtype=torch.float64))
    torch.testing.assert_close(at, torch.tensor(12.92 * edge, dtype=torch.float64))  # 0.040449936
    # The curve is continuous there (the two branches differ by < 1e-7 at the boundary).
    assert abs(float(below) - float(at)) < 1e-6 and abs(float(above) - float(at)) < 1e-6


def test_known_mid_grey_and_numpy_twin():
    x = torch.tensor([0.18, 0.5, 0.002], dtype=torch.float64)
    expected = torch.tensor(
        [1.055 * 0.18 ** (1 / 2.4) - 0.055, 1.055 * 0.5 ** (1 / 2.4) - 0.055, 12.92 * 0.002]
    )
    torch.testing.assert_close(linear_to_display(x), expected.double())
    np.testing.assert_allclose(linear_to_display(x).numpy(), linear_to_srgb(x.numpy()), rtol=0, atol=1e-12)


def test_exposure_scales_before_the_transfer():
    x = torch.tensor([0.05, 0.1, 0.2], dtype=torch.float64)
    torch.testing.assert_close(linear_to_display(x, exposure=2.0), linear_to_display(2.0 * x))
    torch.testing.assert_close(linear_to_display(x, exposure=0.0), torch.zeros(3, dtype=torch.float64))


def test_clamps_hdr_and_negative_values():
    out = linear_to_display(torch.tensor([-1.0, 5.0, 1e6]))
    torch.testing.assert_close(out, torch.tensor([0.0, 1.0, 1.0]))


def test_shape_and_dtype_kept():
    x = torch.rand(2, 4, 5, 3)
    out = linear_to_display(x)
    assert out.shape == x.shape and out.dtype == x.dtype
    assert bool(((out >= 0) & (out <= 1)).all())
