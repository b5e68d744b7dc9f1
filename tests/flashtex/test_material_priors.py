import pytest
import torch
import trimesh

from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.gbuffer import RenderMesh
from flashtex.stage2.priors import BumpTerm, MetallicBinaryTerm, RoughnessSmoothnessTerm, prior_terms
from flashtex.texture.procedural import ProceduralField
from flashtex.texture.ranges import GLTF_RANGES, PAPER_RANGES


@pytest.fixture(scope="module")
def ball() -> RenderMesh:
    s = trimesh.creation.icosphere(subdivisions=2)
    return RenderMesh.from_mesh(Mesh(s.vertices.astype("float32"), s.faces.astype("int64")))


def gen() -> torch.Generator:
    return torch.Generator().manual_seed(0)


class Constant(torch.nn.Module):
    """A field with one trainable metallic value and a roughness that varies with x."""

    def __init__(self, metallic: float, roughness_wave: float = 0.0) -> None:
        super().__init__()
        self.m = torch.nn.Parameter(torch.tensor(metallic))
        self.wave = roughness_wave

    def forward(self, p):
        n = torch.zeros_like(p)
        n[:, 2] = 1.0
        r = 0.5 + self.wave * torch.sin(40 * p[:, :1])
        return {
            "albedo": torch.ones_like(p),
            "metallic": self.m.expand(len(p), 1),
            "roughness": r,
            "normal": n,
        }


@pytest.mark.parametrize("m, expected", [(0.0, 0.0), (1.0, 0.0), (0.5, 0.25), (0.1, 0.09)])
def test_metallic_binary_is_zero_at_the_ends_and_largest_between(ball, m, expected):
    value = MetallicBinaryTerm(ball, weight=2.0, points=64).loss(Constant(m), gen()).detach()
    assert float(value) == pytest.approx(2.0 * expected, abs=1e-6)


@pytest.mark.parametrize("start, direction", [(0.2, -1), (0.7, 1)])
def test_metallic_binary_pushes_towards_the_nearer_end(ball, start, direction):
    field = Constant(start)
    MetallicBinaryTerm(ball, weight=1.0, points=64).loss(field, gen()).backward()
    assert torch.sign(-field.m.grad) == direction


def test_roughness_smoothness_is_zero_for_constant_roughness_and_grows_with_variation(ball):
    term = RoughnessSmoothnessTerm(ball, weight=1.0, points=4096, offset=0.05)
    flat, wavy, wavier = (float(term.loss(Constant(0.0, w), gen()).detach()) for w in (0.0, 0.1, 0.3))
    assert flat == 0.0 and 0 < wavy < wavier
    assert wavier / wavy == pytest.approx(9.0, rel=1e-4)  # quadratic in the amplitude


def test_bump_is_zero_for_a_flat_normal_and_positive_for_relief(ball):
    term = BumpTerm(ball, weight=3.0, points=512)
    assert float(term.loss(ProceduralField(bump=0.0), gen())) == 0.0
    assert float(term.loss(ProceduralField(bump=0.5), gen())) > 0.01


def test_a_zero_weight_skips_the_term(ball):
    terms = prior_terms(ball, 0.0, 0.0, 0.0)
    assert [t.name for t in terms] == ["metallic_binary", "roughness_smooth", "bump"]
    assert {t.kind for t in terms} == {"reg"}

    from flashtex.stage2.config import OptimizeConfig
    from flashtex.stage2.context import StepContext

    ctx = StepContext(0, Constant(0.5), ball, OptimizeConfig(), gen())
    assert all(t(ctx) is None for t in terms) and not ctx.cache  # nothing drawn or evaluated
    assert float(prior_terms(ball, 1.0, 0.0, 0.0)[0](ctx).detach()) == pytest.approx(0.25)


def test_in_a_run_the_regularisers_share_one_field_call(ball):
    """The albedo smoothness and the three priors read one evaluation of the field a step."""
    from flashtex.stage2.config import OptimizeConfig
    from flashtex.stage2.context import StepContext
    from flashtex.stage2.regularisers import AlbedoSmoothnessTerm

    calls = []

    class Counting(Constant):
        def forward(self, pts):
            calls.append(pts.shape[0])
            return super().forward(pts)

    config = OptimizeConfig(reg_points=512)
    ctx = StepContext(0, Counting(0.5), ball, config, gen())
    terms = [AlbedoSmoothnessTerm(ball), *prior_terms(ball, 1.0, 1.0, 1.0)]
    values = [t(ctx) for t in terms]
    assert calls == [2 * 512] and all(v is not None for v in values)
    assert float(values[1].detach()) == pytest.approx(0.25)  # metallic 0.5 everywhere


def test_points_must_be_positive(ball):
    with pytest.raises(ValueError, match="points must be >= 1. Got 0"):
        BumpTerm(ball, 1.0, points=0)


def test_metallic_binary_follows_the_fields_metallic_range(ball):
    field = Constant(0.9)
    field.ranges = PAPER_RANGES  # a paper-range field is as metal as it can be at 0.9
    term = MetallicBinaryTerm(ball, weight=1.0, points=64)
    assert float(term.loss(field, gen()).detach()) == pytest.approx(0.0)
    field.ranges = GLTF_RANGES
    assert float(term.loss(field, gen()).detach()) == pytest.approx(0.09)
