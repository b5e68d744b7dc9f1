"""flashtex.texture.field: the material-field contract (check_material) and field_on."""

import pytest
import torch

from flashtex.texture.field import MATERIAL_CHANNELS, MATERIAL_KEYS, check_material, field_on
from flashtex.texture.procedural import ProceduralField


def material(n: int) -> dict[str, torch.Tensor]:
    return {key: torch.zeros(n, MATERIAL_CHANNELS[key]) for key in MATERIAL_KEYS}


def test_the_contract_is_four_maps_with_their_channels():
    assert MATERIAL_KEYS == ("albedo", "roughness", "metallic", "normal")
    assert MATERIAL_CHANNELS == {"albedo": 3, "roughness": 1, "metallic": 1, "normal": 3}


def test_a_complete_material_passes():
    check_material(material(5), 5)
    check_material(material(0), 0)
    check_material({**material(2), "extra": torch.zeros(7)}, 2)  # extra keys are allowed


@pytest.mark.parametrize("key", MATERIAL_KEYS)
def test_a_missing_key_is_named(key):
    sample = material(4)
    del sample[key]
    with pytest.raises(ValueError, match=f"a material field must return .*; '{key}' is missing"):
        check_material(sample, 4)


@pytest.mark.parametrize(
    "key, shape",
    [
        ("albedo", (4, 4)),
        ("albedo", (3, 3)),
        ("roughness", (4,)),
        ("metallic", (4, 3)),
        ("normal", (1, 4, 3)),
    ],
)
def test_a_wrong_shape_says_expected_and_got(key, shape):
    sample = material(4)
    sample[key] = torch.zeros(shape)
    want = f"material field output '{key}' must have shape (4, {MATERIAL_CHANNELS[key]}). Got {shape}"
    with pytest.raises(ValueError) as info:
        check_material(sample, 4)
    assert str(info.value) == want


def test_the_procedural_field_meets_the_contract():
    for pattern in ("position", "checker", "stripes"):
        check_material(ProceduralField(pattern)(torch.rand(9, 3)), 9)


class Tiny(torch.nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.w = torch.nn.Parameter(torch.ones(3))


class NoParams(torch.nn.Module):
    pass


def test_field_on_returns_a_field_already_there_unchanged():
    f = Tiny()
    assert field_on(f, "cpu") is f
    assert field_on(f, torch.device("cpu")) is f
    empty = NoParams()
    assert field_on(empty, "cpu") is empty
    analytic = ProceduralField()
    assert field_on(analytic, "cpu") is analytic
    assert field_on(analytic, "meta") is analytic  # not a module: follows its input's device


def test_field_on_copies_a_module_that_is_elsewhere():
    f = Tiny()
    moved = field_on(f, "meta")  # a device every machine has, other than the CPU
    assert moved is not f and moved.w.device.type == "meta"
    assert f.w.device.type == "cpu"  # the original is untouched (never moved in place)
    assert torch.equal(f.w.detach(), torch.ones(3))
