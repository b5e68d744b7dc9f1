import pytest
import torch

from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.surface_points import SurfaceSampler
from flashtex.render.cameras import orbit_cameras
from flashtex.render.gbuffer import RenderMesh, render_views, surface
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.context import StepContext, surface_neighbours
from flashtex.stage2.fill import UnseenFillTerm, nearest_points, pixels_showing, unseen_pairs
from flashtex.stage2.loop import optimize_field
from flashtex.stage2.reconstruction import ReconstructionTerm
from flashtex.stage2.regularisers import AlbedoSmoothnessTerm
from flashtex.stage2.schedule import Schedule
from flashtex.texture.hashgrid import HashGridConfig, HashGridField

RED, GREEN = (0.8, 0.1, 0.1), (0.1, 0.7, 0.2)


def quad(half: float, z: float) -> tuple[torch.Tensor, torch.Tensor]:
    v = torch.tensor([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]) * half
    v[:, 2] = z
    return v, torch.tensor([[0, 1, 2], [0, 2, 3]])


@pytest.fixture(scope="module")
def screen():
    """A small red card at z = 0 in front of a large green wall at z = -1, one camera on +Z: the
    card hides the wall's centre (|x|, |y| < 0.4 on the wall, by similar triangles)."""
    (a, fa), (b, fb) = quad(0.3, 0.0), quad(1.0, -1.0)
    v = torch.cat([a, b])
    mesh = RenderMesh(v, torch.cat([fa, fb + 4]), torch.tensor([[0.0, 0, 1]]).expand(8, 3).contiguous())
    return mesh, orbit_cameras([0.0], [0.0], 3.0, 50.0)


def hidden(p: torch.Tensor, half: float = 0.4) -> torch.Tensor:
    """On the wall and behind the card: within ``half`` of the wall's centre."""
    return (p[:, 2] < -0.5) & (p[:, 0].abs() < half) & (p[:, 1].abs() < half)


class CardAndWall:
    """The truth: red card, green wall, dielectric, rough."""

    def __call__(self, p: torch.Tensor) -> dict:
        card = (p[:, 2:] > -0.5).float()
        albedo = card * p.new_tensor(RED) + (1 - card) * p.new_tensor(GREEN)
        n = torch.zeros_like(p)
        n[:, 2] = 1.0
        ones = p.new_ones(p.shape[0], 1)
        return {"albedo": albedo, "roughness": 0.7 * ones, "metallic": 0 * ones, "normal": n}


def test_pixels_showing_tells_hidden_from_open_and_from_silhouettes(screen):
    mesh, cams = screen
    surf = surface(mesh, cams, 64, 64)
    card = torch.tensor([[0.1, 0.2, 0.0], [-0.25, 0.2, 0.0]])
    open_wall = torch.tensor([[0.8, 0.5, -1.0], [0.0, -0.9, -1.0]])
    behind = torch.tensor([[0.2, 0.1, -1.0], [0.0, 0.0, -1.0]])
    edges = torch.tensor([[0.3, 0.0, 0.0], [0.41, 0.0, -1.0]])  # the card's edge; the wall by its silhouette
    assert pixels_showing(torch.cat([card, open_wall]), cams, surf).tolist() == [9] * 4
    assert pixels_showing(behind, cams, surf).tolist() == [0, 0]
    assert all(0 < k < 9 for k in pixels_showing(edges, cams, surf).tolist())
    # Out of the image, or behind the camera: not seen.
    far = torch.tensor([[30.0, 0.0, -1.0], [0.0, 0.0, 5.0]])
    assert pixels_showing(far, cams, surf).tolist() == [0, 0]


def test_nearest_points_is_the_brute_force_nearest():
    g = torch.Generator().manual_seed(0)
    q, c = torch.rand(100, 3, generator=g), torch.rand(37, 3, generator=g)
    assert torch.equal(nearest_points(q, c, chunk=7), torch.cdist(q, c).argmin(1))
    with pytest.raises(ValueError, match="at least one candidate"):
        nearest_points(q, c[:0])


def test_unseen_pairs_are_the_hidden_wall_and_its_nearest_seen_points(screen):
    mesh, cams = screen
    pairs = unseen_pairs(mesh, cams, 64, torch.Generator().manual_seed(0), pool=4096)
    # Area: card 0.36, wall 4, of which 0.64 hidden: 14.7 % unseen, to within a pixel (0.06 on
    # the wall at 64^2) round the card's silhouette.
    assert 0.147 - 0.03 < 1 - pairs.seen_fraction < 0.147 + 0.03
    assert hidden(pairs.unseen, 0.4 + 0.07).all() and hidden(pairs.unseen).float().mean() > 0.99
    # Partners lie on the wall round the hidden square (nearer than the card, 1 away), clear of
    # the band by the card's silhouette.
    assert (pairs.partner[:, 2] < -0.99).all()
    assert not hidden(pairs.partner, 0.4 + 0.03).any()
    gap = (pairs.partner - pairs.unseen).norm(dim=-1)
    assert gap.max() < 0.4 + 0.12  # from the centre to the clear wall past the band
    # ... and no clearly seen point of the wall is nearer than the partner, but for the pool's spacing
    # (4096 points on 4.36 square units: 0.033 apart).
    wall = torch.rand(20000, 2, generator=torch.Generator().manual_seed(1)) * 2 - 1
    wall = torch.cat([wall, -torch.ones(20000, 1)], 1)
    wall = wall[pixels_showing(wall, cams, surface(mesh, cams, 64, 64)) == 9]
    best = torch.cdist(pairs.unseen, wall).min(1).values
    assert (gap <= best + 0.06).all()


def test_fill_paints_the_hidden_wall_like_its_seen_surround(screen):
    """Without the fill, the wall behind the card keeps what the hash grid has there; with it,
    it takes the green of the wall round it, not the card's red."""
    mesh, cams = screen
    light = EnvironmentLight(studio_environment(32))
    refs = render_views(mesh, CardAndWall(), cams, light, 64)
    probe = torch.rand(2000, 2, generator=torch.Generator().manual_seed(2)) * 0.6 - 0.3
    probe = torch.cat([probe, -torch.ones(2000, 1)], 1)  # well inside the hidden square
    error = {}
    for weight in (0.0, 10.0):
        field = HashGridField(HashGridConfig(levels=8, log2_table_size=14, seed=0))
        terms = [
            ReconstructionTerm(refs, cams, light, jitter_deg=0.0),
            UnseenFillTerm(cams, weight, pool=8192),
        ]
        cfg = OptimizeConfig(iterations=80, resolution=64)
        result = optimize_field(field, mesh, terms, cfg)
        with torch.no_grad():
            albedo = result.field(probe)["albedo"]
        error[weight] = (albedo - torch.tensor(GREEN)).abs().mean().item()
    assert error[10.0] < 0.05 and error[10.0] < 0.3 * error[0.0], error


def test_fill_is_skipped_without_weight_or_unseen_surface(screen):
    mesh, cams = screen
    field = HashGridField(HashGridConfig(levels=4, log2_table_size=12))

    def ctx(m):
        return StepContext(0, field, m, OptimizeConfig(resolution=32), torch.Generator())

    assert UnseenFillTerm(cams, 0.0)(ctx(mesh)) is None
    assert UnseenFillTerm(cams, 10.0, pool=512)(ctx(mesh)) is not None
    card_only = RenderMesh(mesh.v_pos[:4], mesh.t_pos_idx[:2], mesh.v_nrm[:4])
    assert UnseenFillTerm(cams, 10.0, pool=512)(ctx(card_only)) is None
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match="fill weight"):
            UnseenFillTerm(cams, bad)
    with pytest.raises(ValueError, match="lambda_fill"):
        OptimizeConfig(lambda_fill=-1.0).validate()


def test_fill_runs_every_step_alone_and_only_in_the_warm_up_with_sds():
    assert all(Schedule(warmup=2).active("fill", i) for i in range(6))
    s = Schedule(warmup=2, alternate=True)
    assert [s.active("fill", i) for i in range(5)] == [True, True, False, False, False]


def test_fill_points_ride_on_the_step_shared_field_call(screen):
    """One field call a step for the regulariser's points and the fill's (a hash grid's backward
    costs about as much for 16k points as for 100k), with the same loss as a call of its own."""
    mesh, cams = screen

    class Counting(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.inner, self.calls = HashGridField(HashGridConfig(levels=4, log2_table_size=12)), 0

        def forward(self, p):
            self.calls += 1
            return self.inner(p)

    field = Counting()
    cfg = OptimizeConfig(iterations=3, resolution=32, reg_points=256)
    result = optimize_field(
        field, mesh, [AlbedoSmoothnessTerm(mesh), UnseenFillTerm(cams, 10.0, pool=1024)], cfg
    )
    assert result.field.calls == 3 and all(set(r) == {"reg", "fill"} for r in result.losses)
    # The shared call's answer is the field at the requested points (a field that varies over
    # space, so answers from other points would give another loss).
    varied = HashGridField(HashGridConfig(levels=4, log2_table_size=12))
    with torch.no_grad():
        varied.encoding.table.normal_(0.0, 1.0, generator=torch.Generator().manual_seed(3))
    term = UnseenFillTerm(cams, 10.0, pool=1024)
    ctx = StepContext(0, varied, mesh, cfg, torch.Generator().manual_seed(0))
    ctx.cache.requests["fill"] = term.request(ctx)
    surface_neighbours(ctx, SurfaceSampler(mesh.v_pos, mesh.t_pos_idx))
    shared = term(ctx)
    alone = StepContext(0, varied, mesh, cfg, torch.Generator())
    alone.cache.requests["fill"] = ctx.cache.requests["fill"]
    assert shared > 1e-3 and torch.allclose(shared, term(alone), rtol=1e-5, atol=1e-7)
