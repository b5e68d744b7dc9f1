import pytest
import torch

from flashtex.stage2.init_from_colors import AlbedoFitTerm
from flashtex.texture.hashgrid import HashGridConfig, HashGridField
from flashtex.texture.procedural import ProceduralField
from flashtex.texture.ranges import GLTF_RANGES, PAPER_RANGES, FieldRanges, preset_ranges, ranges_of


def small(ranges: str) -> HashGridField:
    return HashGridField(HashGridConfig(levels=2, log2_table_size=8, hidden=8, ranges=ranges))


@pytest.mark.parametrize("ranges", ["paper", "gltf"])
def test_a_saturated_field_reaches_the_ends_of_its_ranges(ranges):
    field = small(ranges)
    expected = preset_ranges(ranges)
    with torch.no_grad():
        field.out.weight.zero_()
        for sign, end in ((1e3, 1), (-1e3, 0)):
            field.out.bias.fill_(sign)
            out = field(torch.zeros(4, 3))
            assert float(out["albedo"].min()) == pytest.approx(expected.albedo[end])
            assert float(out["metallic"].min()) == pytest.approx(expected.metallic[end])
            assert float(out["roughness"].min()) == pytest.approx(expected.roughness[end])


def test_the_paper_ranges_stay_the_default_and_gltf_holds_a_real_metal():
    assert HashGridField(HashGridConfig(levels=2, log2_table_size=8)).ranges == PAPER_RANGES
    copper = (0.955, 0.638, 0.538)
    assert max(copper) > PAPER_RANGES.albedo[1] and max(copper) <= GLTF_RANGES.albedo[1]
    assert GLTF_RANGES.metallic == (0.0, 1.0)


def test_ranges_are_checked_and_survive_a_round_trip():
    with pytest.raises(ValueError, match="metallic range"):
        FieldRanges((0.0, 1.0), (0.0, 1.5), (0.08, 1.0))
    with pytest.raises(ValueError, match="ranges must be one of"):
        HashGridConfig(ranges="wide").validate()
    field = small("gltf")
    again = HashGridField.from_dict(field.to_dict())
    assert again.ranges == GLTF_RANGES
    old = field.to_dict()
    del old["config"]["ranges"]  # a field saved before the setting existed
    assert HashGridField.from_dict(old).ranges == PAPER_RANGES


def test_other_fields_may_hold_any_valid_value():
    assert ranges_of(ProceduralField()) == GLTF_RANGES


def test_the_albedo_fit_clamps_to_the_fields_own_range():
    from types import SimpleNamespace

    import trimesh

    from flashtex.mesh.triangle_mesh import Mesh
    from flashtex.render.gbuffer import RenderMesh

    s = trimesh.creation.icosphere(subdivisions=1)
    white = Mesh(
        s.vertices.astype("float32"), s.faces.astype("int64"), v_color=torch.ones(len(s.vertices), 3).numpy()
    )
    for ranges, target in (("paper", 0.8), ("gltf", 1.0)):
        field = small(ranges)
        with torch.no_grad():
            field.out.weight.zero_()
            field.out.bias.fill_(1e3)  # albedo at the top of the range
        ctx = SimpleNamespace(
            mesh=RenderMesh.from_mesh(white), field=field, generator=torch.Generator().manual_seed(0)
        )
        loss = AlbedoFitTerm(white, 64)(ctx)
        assert float(loss.detach()) == pytest.approx(0.0, abs=1e-8), (ranges, target)
