import pytest
import torch

from flashtex.render.cameras import (
    canonical_cameras,
    orbit_cameras,
    rotation_y,
    sample_cameras,
    turned_by_pixels,
)


def test_canonical_views_match_design():
    cams = canonical_cameras()
    assert cams.azimuth_deg.tolist() == [0.0, 180.0, -75.0, 75.0]
    assert cams.elevation_deg.tolist() == [0.0, 0.0, 15.0, 15.0]
    torch.testing.assert_close(cams.eye.norm(dim=1), torch.full((4,), 5.0))
    assert cams.fov_deg.tolist() == [30.0] * 4


def test_front_axis_projects_to_the_centre_of_the_front_view():
    cams = canonical_cameras()
    xy, depth = cams.project(torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), 512, 512)
    torch.testing.assert_close(xy[0, 0], torch.tensor([256.0, 256.0]))  # +Z point, front view
    assert depth[0, 0] == pytest.approx(4.0) and depth[1, 0] == pytest.approx(6.0)  # in front / behind
    assert xy[0, 1, 0] > 256 and xy[1, 1, 0] < 256  # +X is right in the front view, left in the back
    assert xy[0, 2, 1] < 256  # +Y is up (smaller row)
    # Every view looks at the origin, which stays at the image centre.
    torch.testing.assert_close(cams.project(torch.zeros(1, 3), 64, 64)[0][:, 0], torch.full((4, 2), 32.0))
    # Azimuth 75: camera on the +X side; the +X point is nearer than the origin.
    assert depth[3, 1] < 5.0 and depth[2, 1] > 5.0


def test_rays_go_through_pixel_centres():
    cams = orbit_cameras([30.0], [20.0], 4.0, 40.0)
    o, d = cams.rays(8, 12)
    torch.testing.assert_close(d.norm(dim=-1), torch.ones(1, 8, 12))
    points = o + 3.0 * d
    xy, _ = cams.project(points.reshape(1, -1, 3), 8, 12)
    jj, ii = torch.meshgrid(torch.arange(12) + 0.5, torch.arange(8) + 0.5, indexing="xy")
    torch.testing.assert_close(xy.reshape(8, 12, 2), torch.stack([jj, ii], -1), atol=1e-4, rtol=0)


def test_random_views_are_seeded_and_in_range():
    a, b = sample_cameras(64, seed=3), sample_cameras(64, seed=3)
    torch.testing.assert_close(a.eye, b.eye)
    assert not torch.equal(a.eye, sample_cameras(64, seed=4).eye)
    d = a.eye.norm(dim=1)
    assert bool(((d >= 4.0) & (d <= 5.0)).all())
    assert bool(((a.fov_deg >= 20) & (a.fov_deg <= 30)).all())
    assert bool((a.elevation_deg.abs() <= 80).all()) and 5 < float(a.elevation_deg.std()) < 25


def test_straight_down_view_is_well_defined_and_rotation_y():
    cams = orbit_cameras([0.0], [90.0])
    assert torch.isfinite(cams.world_to_cam).all()
    r = cams.world_to_cam[0, :3, :3]
    torch.testing.assert_close(r @ r.T, torch.eye(3), atol=1e-6, rtol=0)
    front = torch.tensor([0.0, 0.0, 1.0])
    torch.testing.assert_close(rotation_y(90.0) @ front, torch.tensor([1.0, 0.0, 0.0]))


def test_bad_arguments():
    with pytest.raises(ValueError, match="same length"):
        orbit_cameras([0.0, 1.0], [0.0])
    with pytest.raises(ValueError, match="fov_deg must be in"):
        orbit_cameras([0.0], [0.0], fov_deg=180.0)


def test_indexing_cameras():
    cams = canonical_cameras()
    assert cams[-1].azimuth_deg.tolist() == [75.0] and len(cams[1:3]) == 2
    with pytest.raises(IndexError):
        cams[4]


def test_turned_by_pixels_moves_the_image_without_parallax():
    cams = canonical_cameras()
    shift = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.5, -0.5], [-0.3, 0.7]])
    turned = turned_by_pixels(cams, shift, 256)
    torch.testing.assert_close(turned.eye, cams.eye)
    r = turned.world_to_cam[:, :3, :3]
    torch.testing.assert_close(r @ r.transpose(1, 2), torch.eye(3).expand(4, 3, 3), atol=1e-6, rtol=0)
    # The origin sits at each view's centre: it moves by exactly the shift (x right, y down).
    xy0 = cams.project(torch.zeros(1, 3), 256, 256)[0][:, 0]
    xy1 = turned.project(torch.zeros(1, 3), 256, 256)[0][:, 0]
    torch.testing.assert_close(xy1 - xy0, shift, atol=1e-4, rtol=0)
    # Points near and far move alike (a turn, not an orbit): within 5 % of the shift.
    pts = torch.tensor([[0.8, 0.6, 0.9], [-0.9, -0.7, -0.8]])
    moved = turned.project(pts, 256, 256)[0] - cams.project(pts, 256, 256)[0]
    assert float((moved - shift[:, None]).abs().max()) < 0.05
