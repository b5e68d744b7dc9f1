import numpy as np
import pytest

from flashtex.texture.uv_raster import rasterize_uv, uv_layout_is_usable

SQUARE_UV = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
SQUARE_T = np.array([[0, 1, 2], [0, 2, 3]])


def test_full_square_covers_every_texel_once():
    r = rasterize_uv(SQUARE_UV, SQUARE_T, 64)
    assert r.mask().all() and len(r.texel) == 64 * 64 and r.overlap <= 64  # only the shared diagonal
    np.testing.assert_allclose(r.bary.sum(1), 1.0, atol=1e-6)
    assert (r.bary >= 0).all()


def test_barycentrics_reproduce_texel_centres():
    rng = np.random.default_rng(0)
    uv = rng.uniform(0.05, 0.95, size=(30, 2))
    t = rng.integers(0, 30, size=(20, 3))
    r = rasterize_uv(uv, t, 128)
    centre = np.stack([(r.texel % 128 + 0.5) / 128, (r.texel // 128 + 0.5) / 128], 1)
    recon = np.einsum("nk,nkc->nc", r.bary, uv[t[r.face]])
    np.testing.assert_allclose(recon, centre, atol=1e-5)


def test_chunking_gives_the_same_result():
    rng = np.random.default_rng(1)
    uv, t = rng.uniform(size=(40, 2)), rng.integers(0, 40, size=(60, 3))
    a, b = rasterize_uv(uv, t, 96), rasterize_uv(uv, t, 96, max_candidates=500)
    np.testing.assert_array_equal(a.texel, b.texel)
    np.testing.assert_array_equal(a.face, b.face)


def test_overlapping_layout_is_not_usable():
    assert uv_layout_is_usable(SQUARE_UV, SQUARE_T)
    stacked = np.concatenate([SQUARE_T, SQUARE_T])
    assert not uv_layout_is_usable(SQUARE_UV, stacked)
    assert not uv_layout_is_usable(SQUARE_UV * 2.0, SQUARE_T)  # tiles outside [0, 1]


def test_bad_arguments():
    with pytest.raises(ValueError, match=r"v_uv must have shape \(V, 2\)"):
        rasterize_uv(np.zeros((3, 3)), SQUARE_T, 8)
    with pytest.raises(ValueError, match="resolution must be in"):
        rasterize_uv(SQUARE_UV, SQUARE_T, 0)
