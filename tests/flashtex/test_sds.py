"""flashtex.stage2.sds: schedules, weighting, the SDS loss's gradient and the SDS term on a small mesh.

The diffusion model is stood in for by :class:`guidance_stand_in.PoolGuidance`.
"""

from __future__ import annotations

import pytest
import torch
import trimesh
from guidance_stand_in import PoolGuidance

from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.cameras import orbit_cameras
from flashtex.render.gbuffer import RenderMesh
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.context import StepContext
from flashtex.stage2.noise_level import reference_sigma
from flashtex.stage2.schedule import Schedule
from flashtex.stage2.sds import SDSConfig, SDSTerm, annealed, sds_loss, sds_weight, view_names
from flashtex.texture.hashgrid import HashGridConfig, HashGridField


@pytest.fixture(scope="module")
def ball() -> RenderMesh:
    m = trimesh.creation.icosphere(subdivisions=2)
    return RenderMesh.from_mesh(Mesh(m.vertices.astype("float32") * 0.8, m.faces.astype("int64")))


def small_field(seed: int = 0) -> HashGridField:
    torch.manual_seed(seed)
    return HashGridField(HashGridConfig(levels=4, log2_table_size=10, hidden=16))


def context(mesh, field, step=60, iterations=100, seed=0, device="cpu") -> StepContext:
    mesh, field = mesh.to(device), field.to(device)
    config = OptimizeConfig(iterations=iterations, resolution=32)
    return StepContext(step, field, mesh, config, torch.Generator().manual_seed(seed), Schedule(warmup=50))


def test_schedules_and_weight():
    assert annealed(0.0, 0.1, 0.02) == pytest.approx(0.1)
    assert annealed(1.0, 0.1, 0.02) == pytest.approx(0.02)
    assert annealed(0.5, 1.0, 0.0) == pytest.approx(0.5)
    assert annealed(2.0, 1.0, 0.0) == 0.0
    assert sds_weight(0.81) == pytest.approx(0.9 * 0.19)
    with pytest.raises(ValueError, match="alpha_bar"):
        sds_weight(0.0)


def test_view_names_follow_azimuth():
    cams = orbit_cameras([0.0, 30.0, 90.0, -75.0, 180.0, 200.0, 359.0], [0.0] * 7)
    assert view_names(cams) == ["front", "front", "side", "side", "back", "back", "front"]


def test_sds_loss_gradient_is_clipped_weighted_residual():
    g = torch.Generator().manual_seed(0)
    latents = torch.randn(2, 4, 3, 3, generator=g, requires_grad=True)
    residual = torch.randn(2, 4, 3, 3, generator=g)
    sds_loss(latents, residual, 0.3, 0.1).backward()
    expected = (0.3 * residual).clamp(-0.1, 0.1) / 2
    torch.testing.assert_close(latents.grad, expected)
    with pytest.raises(ValueError, match="one shape"):
        sds_loss(latents, residual[:1], 0.3, 0.1)


def test_config_checks():
    with pytest.raises(ValueError, match="t_min"):
        SDSConfig(t_min=0.2, t_max=0.1).validate()
    with pytest.raises(ValueError, match="condition_mode"):
        SDSConfig(condition_mode="canny").validate()


def test_gradient_reaches_the_field_and_depends_on_the_control_image(ball, device):
    light = EnvironmentLight(studio_environment(32)).to(device)
    grads = []
    for mode in ("light", "depth"):
        field = small_field().to(device)
        term = SDSTerm(PoolGuidance(), light, SDSConfig(condition_mode=mode, batch_size=2, canonical_every=0))
        loss = term(context(ball, field, device=device))
        loss.backward()
        g = torch.cat([p.grad.flatten() for p in field.parameters() if p.grad is not None])
        assert torch.isfinite(g).all() and g.abs().sum() > 0
        grads.append(g)
        assert term.last_condition.shape == (2, 32, 32, 3)
    # Same views, light and noise (same seed); only the conditioning image differs.
    assert not torch.allclose(grads[0], grads[1])


def test_schedule_canonical_views_and_view_prompts(ball):
    guidance = PoolGuidance()
    light = EnvironmentLight(studio_environment(32))
    term = SDSTerm(guidance, light, SDSConfig(batch_size=2, view_prompts=True))
    field = small_field()
    steps = [50, 52, 54, 56, 99]
    for step in steps:
        term(context(ball, field, step=step))
    ts = [c["sigma"] for c in guidance.calls]
    assert ts[0] == pytest.approx(reference_sigma(0.1)) and ts[-1] == pytest.approx(reference_sigma(0.02))
    assert all(a > b for a, b in zip(ts, ts[1:], strict=False))
    assert guidance.calls[0]["strength"] == pytest.approx(1.0)
    assert guidance.calls[-1]["strength"] == pytest.approx(0.0)
    # The 4th SDS call is at the four canonical views (front, back, side, side).
    assert guidance.calls[3]["names"] == ["front", "back", "side", "side"]
    assert len(guidance.calls[0]["names"]) == 2


def test_albedo_shading_ignores_the_light(ball):
    field = small_field()
    images = []
    for intensity in (1.0, 3.0):
        light = EnvironmentLight(studio_environment(32), intensity=intensity)
        term = SDSTerm(
            PoolGuidance(), light, SDSConfig(shading="albedo", condition_mode="depth", canonical_every=1)
        )
        term(context(ball, field))
        images.append(term.last_render)
    torch.testing.assert_close(images[0], images[1])


def test_same_seed_same_loss(ball, device):
    light = EnvironmentLight(studio_environment(32)).to(device)
    values = []
    for _ in range(2):
        term = SDSTerm(PoolGuidance(), light, SDSConfig(batch_size=2))
        values.append(float(term(context(ball, small_field(), seed=3, device=device)).detach()))
    assert values[0] == values[1]
