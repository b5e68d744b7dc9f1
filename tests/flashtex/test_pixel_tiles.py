"""The reconstruction's pixel sampler (flashtex.stage2.pixel_tiles): every pixel equally likely,
tiles that are the views' own pixels, and a loss that is the full loss when every tile is kept."""

import numpy as np
import pytest
import torch
import trimesh

from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.normalize import normalize_mesh
from flashtex.mesh.triangle_mesh import Mesh
from flashtex.render.cameras import canonical_cameras
from flashtex.render.gbuffer import RenderMesh, render_views, surface
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.context import StepContext
from flashtex.stage2.loop import optimize_field
from flashtex.stage2.pixel_tiles import PixelTiles
from flashtex.stage2.reconstruction import ReconstructionTerm
from flashtex.texture.bake import ensure_uv
from flashtex.texture.hashgrid import HashGridConfig, HashGridField
from flashtex.texture.procedural import ProceduralField

RES = 64


@pytest.fixture(scope="module")
def scene():
    tm = trimesh.creation.torus(1.0, 0.4, major_sections=24, minor_sections=12)
    v, to_world = normalize_mesh(np.asarray(tm.vertices))
    mesh = ensure_uv(Mesh(v, np.asarray(tm.faces, dtype=np.int64), None, to_world, "torus"), resolution=256)
    rm = RenderMesh.from_mesh(mesh)
    light = EnvironmentLight(studio_environment(32))
    cams = canonical_cameras()
    refs = render_views(rm, ProceduralField("checker", 2.0, roughness=0.4), cams, light, RES)
    return rm, light, cams, refs


def window_pixels(tiles: PixelTiles) -> set[int]:
    out = set()
    for n, (y0, x0, h, w) in enumerate(tiles.windows):
        for y in range(y0, y0 + h):
            out.update((n * RES + y) * RES + x for x in range(x0, x0 + w))
    return out


def test_every_tile_kept_covers_each_window_pixel_once_whatever_the_offset(scene):
    rm, _, cams, _ = scene
    tiles = PixelTiles(rm, cams, RES, 1.0, 0.0, 1.0, tile=16)
    expected = window_pixels(tiles)
    assert 0 < len(expected) < len(cams) * RES * RES  # the windows crop the background
    for seed in range(6):  # six grid offsets
        pixels = tiles.draw(torch.Generator().manual_seed(seed)).pixels.flatten()
        inside = pixels[pixels < len(cams) * RES * RES].tolist()
        assert len(inside) == len(set(inside)), "a pixel was in two tiles"
        assert set(inside) == expected, "a window pixel was in no tile"


def test_each_pixel_is_drawn_with_the_fraction_as_its_probability(scene):
    rm, _, cams, _ = scene
    tiles = PixelTiles(rm, cams, RES, 0.25, 0.0, 1.0, tile=16)
    counts = torch.zeros(len(cams) * RES * RES + 1)
    g = torch.Generator().manual_seed(0)
    draws = 400
    for _ in range(draws):
        counts.index_add_(0, tiles.draw(g).pixels.flatten(), torch.ones(tiles.count * 16 * 16))
    seen = counts[sorted(window_pixels(tiles))] / draws
    share = tiles.count / tiles.candidates
    # Binomial(400, 0.25): a standard deviation of 0.022 per pixel.
    assert abs(float(seen.mean()) - share) < 0.01
    assert float(seen.min()) > share - 0.12 and float(seen.max()) < share + 0.12


def test_tiles_hold_the_views_own_surface(scene):
    rm, _, cams, _ = scene
    full = surface(rm, cams, RES, RES)
    tiles = PixelTiles(rm, cams, RES, 0.5, 0.0, 0.0, tile=16)  # no jitter: shift 0 is the view itself
    batch = tiles.draw(torch.Generator().manual_seed(1))
    inside = batch.pixels < len(cams) * RES * RES
    assert bool(batch.surf.mask.any())
    for name in ("points", "normals", "view_dirs", "uv"):
        want = getattr(full, name).reshape(-1, getattr(full, name).shape[-1])[batch.pixels[inside]]
        assert torch.allclose(getattr(batch.surf, name)[inside], want, atol=1e-6), name
    assert torch.equal(batch.surf.mask[inside], full.mask.reshape(-1)[batch.pixels[inside]])
    assert not bool(batch.surf.mask[~inside].any())


def reconstruction_loss(scene, fraction: float, ssim: float, occlusion: bool = False) -> float:
    rm, light, cams, refs = scene
    cfg = OptimizeConfig(resolution=RES, jitter_deg=0.0, pixel_jitter=0.0, occlusion=occlusion)
    term = ReconstructionTerm(
        refs * 0.9, cams, light, ssim_weight=ssim, jitter_deg=0.0, pixel_jitter=0.0,
        occlusion=occlusion, pixel_fraction=fraction,
    )  # fmt: skip
    field = HashGridField(HashGridConfig(levels=4, log2_table_size=10, hidden=16, seed=2))
    return float(term(StepContext(0, field, rm, cfg, torch.Generator().manual_seed(0))).detach())


@pytest.mark.parametrize("occlusion", [False, True])
def test_with_every_tile_kept_the_l2_loss_is_the_full_images_loss(scene, occlusion):
    full = reconstruction_loss(scene, 1.0, 0.0, occlusion)
    tiled = reconstruction_loss(scene, 0.9999, 0.0, occlusion)  # every tile, through the tiled path
    assert full > 1.0
    assert tiled == pytest.approx(full, rel=1e-5)
    # A quarter of the tiles: another estimate of the same loss, not the same number.
    assert reconstruction_loss(scene, 0.25, 0.0, occlusion) != pytest.approx(full, rel=1e-5)


def test_a_tiled_run_is_deterministic_and_lowers_the_loss(scene):
    rm, light, cams, refs = scene

    def run(seed):
        cfg = OptimizeConfig(iterations=30, resolution=RES, seed=seed, jitter_deg=0.0, pixel_fraction=0.25)
        field = HashGridField(HashGridConfig(levels=8, log2_table_size=14, seed=0))
        term = ReconstructionTerm.from_config(refs, cams, light, cfg)
        return optimize_field(field, rm, [term], cfg), term

    (a, term), (b, _) = run(3), run(3)
    recon = [r["recon"] for r in a.losses]
    assert recon == [r["recon"] for r in b.losses]
    assert np.mean(recon[-5:]) < 0.5 * np.mean(recon[:3])
    assert term.last_render.shape == (len(cams), RES, RES, 3)  # the preview canvas: whole views
    assert float(term.last_render.amax()) > 0.1
