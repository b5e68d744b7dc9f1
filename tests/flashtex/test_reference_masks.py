"""Reference views with masks and with cameras of their own, through train_texture."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
import trimesh
from rigs import TO_WORLD, artist_cameras

from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.cameras import canonical_cameras, orbit_cameras
from flashtex.render.gbuffer import RenderMesh, render_views, surface
from flashtex.render.rig import cameras_from_rig, read_rig, rig_from_cameras
from flashtex.render.view_kit import cameras_json
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.fill import unseen_pairs
from flashtex.stage2.train import train_texture
from flashtex.texture.bake import ensure_uv
from flashtex.texture.hashgrid import HashGridConfig, HashGridField
from flashtex.texture.procedural import ProceduralField

RES = 48


@pytest.fixture(scope="module")
def scene():
    m = trimesh.creation.icosphere(subdivisions=3)
    mesh = ensure_uv(Mesh(m.vertices.astype("float32") * 0.8, m.faces.astype("int64"), name="ball"))
    light = EnvironmentLight(studio_environment(32))
    return mesh, light


def field() -> HashGridField:
    return HashGridField(HashGridConfig(levels=6, log2_table_size=12, hidden=16, seed=0))


@pytest.mark.parametrize("fraction", [1.0, 0.25])
def test_pixels_outside_the_masks_count_for_nothing(scene, fraction):
    mesh, light = scene
    cams = canonical_cameras()
    refs = render_views(RenderMesh.from_mesh(mesh), ProceduralField("checker", 2.0), cams, light, RES)
    masks = torch.ones(4, RES, RES)
    masks[:, :, : RES // 2] = 0.0  # the left half of every view shows nothing to fit
    garbage = refs.clone()
    garbage[:, :, : RES // 2] = torch.tensor([1.0, 0.0, 0.0])
    cfg = OptimizeConfig(iterations=4, resolution=RES, pixel_fraction=fraction, lambda_fill=10.0)

    def losses(references, m):
        run = train_texture(mesh, field(), references, cams, light, cfg, warmup=4, masks=m)
        return [step["recon"] for step in run.losses]

    assert losses(refs, masks) == losses(garbage, masks)  # what the masks leave out changes nothing
    assert losses(refs, None) != losses(garbage, None)  # without them it does (the check can fail)
    rgba = torch.cat([garbage, masks[..., None]], -1)  # alpha is the same mask
    assert losses(rgba, None) == losses(refs, masks)


def test_surface_only_masked_out_pixels_show_is_unseen_and_filled(scene):
    mesh, _ = scene
    rm, cams = RenderMesh.from_mesh(mesh), canonical_cameras()
    masks = torch.ones(4, RES, RES)
    masks[:, : RES // 2] = 0.0  # the top half of every view
    full = unseen_pairs(rm, cams, RES, torch.Generator().manual_seed(0), pool=4096)
    half = unseen_pairs(rm, cams, RES, torch.Generator().manual_seed(0), pool=4096, masks=masks)
    assert half.seen_fraction < full.seen_fraction - 0.1
    assert float(half.unseen[:, 1].mean()) > 0.2  # the unseen points are the upper ones


def psnr(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor) -> float:
    mse = float(((a - b) ** 2)[mask].mean())
    return 10 * np.log10(1.0 / max(mse, 1e-12))


def test_views_at_a_rig_of_their_own_come_back_as_faithful_as_views_at_the_canonical_cameras(scene, tmp_path):
    mesh, light = scene
    rm = RenderMesh.from_mesh(mesh)
    truth = ProceduralField("stripes", 4.0, roughness=0.5, metallic=0.0)
    held_out = orbit_cameras([45.0, 135.0, -135.0, 0.0], [10.0, -10.0, 25.0, 60.0])
    target = render_views(rm, truth, held_out, light, RES)
    seen = surface(rm, held_out, RES, RES).mask
    cfg = OptimizeConfig(iterations=60, resolution=RES, jitter_deg=0.0)

    def score(cams, given=None) -> float:
        refs = render_views(rm, truth, cams, light, RES)
        run = train_texture(mesh, field(), refs, given if given is not None else cams, light, cfg, warmup=60)
        return psnr(render_views(rm, run.field, held_out, light, RES), target, seen)

    # Six cameras of an artist's own (aimed off centre, rolled, any distance and fov), written
    # to cameras.json in a file frame and read back: the fit uses them exactly.
    artist = artist_cameras()
    path = tmp_path / "cameras.json"
    path.write_text(cameras_json(rig_from_cameras(artist, TO_WORLD, RES)))
    from_file = cameras_from_rig(read_rig(path), TO_WORLD)
    assert torch.allclose(from_file.world_to_cam, artist.world_to_cam, atol=1e-5)
    rig_score = score(artist, from_file)
    # As faithful as views at the canonical cameras (measured: 31.6 dB against 29.6).
    canonical_score = score(canonical_cameras())
    assert rig_score > canonical_score - 0.5, (rig_score, canonical_score)
    # The same views told the wrong cameras (fields of view 10 % off) fit much worse (23.5 dB).
    assert score(artist, replace(from_file, fov_deg=from_file.fov_deg * 1.1)) < rig_score - 3.0
