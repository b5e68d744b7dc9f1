"""flashtex.stage2.train.train_texture, the one stage-2 entry point, and the settings it takes from sds."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from guidance_stand_in import PoolGuidance

import flashtex.core.draws
from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.cameras import canonical_cameras
from flashtex.render.gbuffer import RenderMesh, render_views
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.sds import SDSConfig, shading_for, view_prompts
from flashtex.stage2.train import train_texture
from flashtex.texture.bake import ensure_uv
from flashtex.texture.hashgrid import HashGridConfig, HashGridField
from flashtex.texture.procedural import ProceduralField


@pytest.fixture(scope="module")
def scene():
    m = trimesh.creation.icosphere(subdivisions=2)
    mesh = ensure_uv(Mesh(m.vertices.astype("float32") * 0.8, m.faces.astype("int64"), name="ball"))
    light = EnvironmentLight(studio_environment(32))
    refs = render_views(
        RenderMesh.from_mesh(mesh), ProceduralField("checker", 2.0), canonical_cameras(), light, 32
    )
    return mesh, light, refs


def field() -> HashGridField:
    return HashGridField(HashGridConfig(levels=4, log2_table_size=10, hidden=16))


def test_reconstruction_only_trains_on_the_device_and_reports_progress(scene, device):
    mesh, light, refs = scene
    seen = []
    given = field()
    result = train_texture(
        mesh, given, refs, light=light, config=OptimizeConfig(iterations=12, resolution=32), device=device,
        on_step=lambda step, total, preview: seen.append((step, total, preview)), preview_every=5,
    )  # fmt: skip
    assert [s[:2] for s in seen] == [(i, 12) for i in range(1, 13)]
    shown = {step: p for step, _, p in seen if p is not None}
    assert sorted(shown) == [5, 10, 12]  # every 5th step and the last
    assert all(p.shape == (32, 32, 3) and p.device.type == "cpu" for p in shown.values())
    priors = {"metallic_binary", "roughness_smooth", "bump"}  # on by default
    # The ball's poles are out of the canonical views: the fill runs too.
    assert all(set(r) == {"recon", "reg", "fill", *priors} for r in result.losses)
    assert next(result.field.parameters()).device.type == device.type
    assert next(given.parameters()).device.type == "cpu"  # the input is left where it was


def test_with_guidance_warmup_then_sds_alternates_and_the_preview_follows_the_kind(scene, device):
    mesh, light, refs = scene
    guidance = PoolGuidance()
    previews = {}
    result = train_texture(
        mesh, field(), refs, light=light, config=OptimizeConfig(iterations=8, resolution=32), warmup=3,
        guidance=guidance, sds=SDSConfig(batch_size=2, canonical_every=0), device=device,
        on_step=lambda step, total, preview: previews.__setitem__(step, preview), preview_every=1,
    )  # fmt: skip
    kinds = ["sds" if "sds" in r else "recon" for r in result.losses]
    assert kinds == ["recon"] * 3 + ["sds", "recon"] * 2 + ["sds"]
    assert ["fill" in r for r in result.losses] == [True] * 3 + [False] * 5  # then SDS paints them
    assert len(guidance.calls) == 3
    # An SDS step shows the SDS render (2 random views), a reconstruction step a reference view.
    sds_step, recon_step = 4, 5
    assert not torch.equal(previews[sds_step], previews[recon_step])
    assert previews[sds_step].shape == previews[recon_step].shape == (32, 32, 3)


def test_sds_settings_follow_the_condition_mode():
    assert SDSConfig.for_condition("light").shading == "pbr" == shading_for(None)
    assert SDSConfig.for_condition("depth", batch_size=2).shading == "albedo"
    assert SDSConfig.for_condition("normal").batch_size == 4
    assert view_prompts("a vase") == {
        "front": "a vase, front view",
        "side": "a vase, side view",
        "back": "a vase, back view",
    }


def test_bad_settings_are_refused(scene):
    mesh, light, refs = scene
    with pytest.raises(ValueError, match="preview_every must be >= 1"):
        train_texture(mesh, field(), refs, preview_every=0)
    with pytest.raises(ValueError, match="got 3 reference views for 4 cameras"):
        train_texture(mesh, field(), refs[:3], light=light)
    with pytest.raises(ValueError, match=r"warmup must be in \[0, 10000\]. Got -1"):
        train_texture(mesh, field(), refs, light=light, warmup=-1)


def test_draws_come_from_the_cpu_generator_in_order():
    g = torch.Generator().manual_seed(7)
    a = flashtex.core.draws.normal((3, 2), g, "cpu")
    g2 = torch.Generator().manual_seed(7)
    np.testing.assert_array_equal(a.numpy(), torch.randn(3, 2, generator=g2).numpy())
    assert (
        0.0 <= flashtex.core.draws.uniform(g, 2.0, 3.0) - 2.0 < 1.0
        and 0 <= flashtex.core.draws.integer(g, 5) < 5
    )
