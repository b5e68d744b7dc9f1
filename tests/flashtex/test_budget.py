import math

import pytest

from flashtex.core.budget import (
    MemoryBudgetError,
    bake_bytes,
    check_fits,
    condition_bytes,
    format_bytes,
    images_bytes,
    mesh_load_bytes,
    parse_bytes,
    turntable_bytes,
)


def test_estimates_grow_with_what_they_scale_with():
    one = condition_bytes(1, 512)
    assert condition_bytes(2, 512) - one == images_bytes(1, 512, 512) * 4  # 48 B/px kept
    assert condition_bytes(1, 512, supersample=2) > 3 * one
    assert turntable_bytes(2, 512) - turntable_bytes(1, 512) == images_bytes(1, 512, 512) * 4
    assert turntable_bytes(1, 512, supersample=2) > turntable_bytes(1, 512, supersample=1)
    assert bake_bytes(2048) == 4 * bake_bytes(1024)
    assert mesh_load_bytes(2_000_000) == 2 * mesh_load_bytes(1_000_000)


def test_the_issue_cases_are_far_over_a_24_gib_machine():
    gib = 2**30
    assert condition_bytes(5000, 2048) > 30 * 24 * gib
    assert turntable_bytes(360, 2048, 2) > 2 * 24 * gib
    assert mesh_load_bytes(50_000_000) > 24 * gib


def test_check_fits_message_says_asked_free_and_what_to_lower():
    check_fits("x", 10, 10, "RAM", "y")
    with pytest.raises(MemoryBudgetError) as info:
        check_fits("a bake at 4096x4096", bake_bytes(4096), 2**30, "memory on cuda:0", "the resolution")
    assert str(info.value) == (
        "a bake at 4096x4096 needs about 4.38 GiB of memory on cuda:0, but 1 GiB is free; "
        "lower the resolution"
    )
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    "text, expected",
    [("16GiB", 16 * 2**30), ("16 G", 16 * 2**30), ("512MB", 512 * 2**20), ("1.5k", 1536), ("2e9", 2e9)],
)
def test_parse_bytes(text, expected):
    assert parse_bytes(text) == expected


@pytest.mark.parametrize("text", ["", "lots", "-1G", "0", "nan", "inf", "1e400G", "16 XB", "1..2G"])
def test_parse_bytes_refuses_junk(text):
    with pytest.raises(ValueError, match="a memory size must be a positive number"):
        parse_bytes(text)


def test_format_bytes():
    assert format_bytes(0) == "0 B"
    assert format_bytes(1023) == "1023 B"
    assert format_bytes(1024) == "1 KiB"
    assert format_bytes(938.4 * 2**30) == "938 GiB"
    assert format_bytes(math.ldexp(1, 60)) == "1.02e+03 PiB"
