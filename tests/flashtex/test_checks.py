import doctest
import re

import numpy as np
import pytest
import torch

import flashtex.core.checks
from flashtex.core.checks import (
    check_broadcast_inputs,
    check_number,
    check_same_device,
    check_shape,
    check_tensor,
)


def test_doctests():
    assert doctest.testmod(flashtex.core.checks).failed == 0


@pytest.mark.parametrize("shape", [(3,), (5, 3), (2, 4, 4, 3)])
def test_star_takes_any_number_of_leading_dims(shape):
    check_shape("dirs", torch.zeros(shape), ("*", 3))


@pytest.mark.parametrize("shape", [(), (5, 2), (3, 1)])
def test_star_still_checks_the_trailing_dims(shape):
    with pytest.raises(ValueError, match=re.escape(f"dirs must have shape (..., 3). Got {tuple(shape)}")):
        check_shape("dirs", torch.zeros(shape), ("*", 3))


def test_ints_match_and_strings_are_free():
    check_shape("v_pos", np.zeros((7, 3)), ("V", 3))
    check_shape("image", torch.zeros(1, 4, 5, 3), ("N", "H", "W", 3))
    with pytest.raises(ValueError, match=r"v_pos must have shape \(V, 3\)\. Got \(7, 3, 1\)"):
        check_shape("v_pos", np.zeros((7, 3, 1)), ("V", 3))
    with pytest.raises(ValueError, match=r"mask must have shape \(4, 5\)\. Got \(4, 6\)"):
        check_shape("mask", torch.zeros(4, 6), torch.Size([4, 5]))
    with pytest.raises(ValueError, match=r"counts must have shape \(N,\)\. Got \(2, 2\)"):
        check_shape("counts", torch.zeros(2, 2), ("N",))


def test_no_shape_is_a_type_error():
    with pytest.raises(TypeError, match="v_pos must be an array or tensor. Got list"):
        check_shape("v_pos", [[0.0, 0.0, 0.0]], ("V", 3))
    with pytest.raises(TypeError, match="uv must be a torch.Tensor. Got ndarray"):
        check_tensor("uv", np.zeros(2))


def test_same_device_names_both():
    check_same_device("a", torch.zeros(1), "b", torch.zeros(2))
    with pytest.raises(ValueError, match="v_nrm is on meta but v_pos is on cpu"):
        check_same_device("v_nrm", torch.zeros(1, device="meta"), "v_pos", torch.zeros(1))


def test_broadcast_inputs():
    check_broadcast_inputs(n=(torch.zeros(2, 1, 3), 3), r=(torch.zeros(4, 1), 1))
    with pytest.raises(ValueError, match=r"r must have shape \(\.\.\., 1\)\. Got \(4, 2\)"):
        check_broadcast_inputs(n=(torch.zeros(4, 3), 3), r=(torch.zeros(4, 2), 1))
    with pytest.raises(TypeError, match="r must be a torch.Tensor. Got float"):
        check_broadcast_inputs(n=(torch.zeros(4, 3), 3), r=(0.5, 1))


@pytest.mark.parametrize("value", [True, "1", float("nan"), float("-inf")])
def test_number_refuses_non_finite_and_non_numbers(value):
    with pytest.raises(ValueError, match="x must be a finite number"):
        check_number("x", value)


def test_number_lower_bound():
    check_number("x", 0, low=0.0)
    with pytest.raises(ValueError, match=r"x must be >= 0.0. Got -0.5"):
        check_number("x", -0.5, low=0.0)
