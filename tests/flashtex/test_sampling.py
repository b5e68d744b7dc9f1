"""flashtex.mesh.surface_points.SurfaceSampler: area-weighted uniform points on a triangle mesh."""

import pytest
import torch

from flashtex.mesh.surface_points import SurfaceSampler


def gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


@pytest.fixture
def two_triangles():
    """Two triangles in z = 0: face 0 has area 0.5, face 1 (scaled by 3) has area 4.5."""
    v = torch.tensor([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [5, 0, 0], [2, 3, 0]], dtype=torch.float32)
    t = torch.tensor([[0, 1, 2], [3, 4, 5]])
    return v, t


def test_shapes_and_dtypes(two_triangles):
    s = SurfaceSampler(*two_triangles)
    face, bary = s.sample(100, gen())
    assert face.shape == (100,) and face.dtype == torch.int64
    assert bary.shape == (100, 3) and bary.dtype == torch.float32
    pts = s.points(face, bary)
    assert pts.shape == (100, 3) and pts.dtype == torch.float32


def test_barycentrics_are_valid(two_triangles):
    _, bary = SurfaceSampler(*two_triangles).sample(5000, gen())
    assert bool((bary >= 0).all()) and bool((bary <= 1).all())
    torch.testing.assert_close(bary.sum(1), torch.ones(5000))


def test_faces_are_chosen_by_area(two_triangles):
    s = SurfaceSampler(*two_triangles)
    torch.testing.assert_close(s.weights, torch.tensor([0.1, 0.9]))
    face, _ = s.sample(20000, gen())
    # Binomial(20000, 0.1): std 42, so 0.1 +- 0.01 is a 4.7 sigma band.
    assert abs(float((face == 0).float().mean()) - 0.1) < 0.01


def test_points_lie_on_their_face_and_are_uniform_on_it():
    v = torch.tensor([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    s = SurfaceSampler(v, torch.tensor([[0, 1, 2]]))
    pts = s.points(*s.sample(20000, gen(1)))
    assert bool((pts[:, 2] == 0).all()) and bool((pts[:, :2] >= 0).all())
    assert bool((pts[:, 0] + pts[:, 1] <= 1 + 1e-6).all())
    # A uniform point in this triangle has mean (1/3, 1/3) and Var x = 1/18 (std of the mean 0.0017).
    torch.testing.assert_close(pts[:, :2].mean(0), torch.tensor([1 / 3, 1 / 3]), atol=0.01, rtol=0)
    torch.testing.assert_close(pts[:, 0].var(), torch.tensor(1 / 18), atol=0.003, rtol=0)
    # Uniform, not bunched at a corner: the quarter of the area nearest the right angle
    # (x + y < 1/2) holds a quarter of the points.
    assert abs(float((pts[:, 0] + pts[:, 1] < 0.5).float().mean()) - 0.25) < 0.015


def test_points_interpolate_the_corners(two_triangles):
    s = SurfaceSampler(*two_triangles)
    face = torch.tensor([1, 1, 0])
    bary = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.5, 0.5], [0.2, 0.3, 0.5]])
    torch.testing.assert_close(s.points(face, bary), torch.tensor([[2, 0, 0], [3.5, 1.5, 0], [0.3, 0.5, 0]]))


def test_same_seed_same_draws_other_seed_others(two_triangles):
    s = SurfaceSampler(*two_triangles)
    f1, b1 = s.sample(64, gen(7))
    f2, b2 = s.sample(64, gen(7))
    assert torch.equal(f1, f2) and torch.equal(b1, b2)
    _, b3 = s.sample(64, gen(8))
    assert not torch.equal(b1, b3)
    # One generator goes on: the next draw differs from the first.
    g = gen(7)
    first, second = s.sample(64, g)[1], s.sample(64, g)[1]
    assert torch.equal(first, b1) and not torch.equal(first, second)


def test_a_degenerate_face_is_never_drawn():
    v = torch.tensor([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [3, 0, 0], [4, 0, 0]])
    s = SurfaceSampler(v, torch.tensor([[3, 4, 5], [0, 1, 2]]))  # face 0: collinear, area 0
    face, _ = s.sample(1000, gen())
    assert bool((face == 1).all())


def test_zero_area_mesh_is_refused():
    v = torch.tensor([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    with pytest.raises(ValueError, match="the mesh has zero surface area"):
        SurfaceSampler(v, torch.tensor([[0, 1, 2]]))


def test_nan_positions_are_refused():
    v = torch.tensor([[0.0, 0, 0], [1, 0, 0], [float("nan"), 1, 0]])
    with pytest.raises(ValueError, match="zero surface area"):
        SurfaceSampler(v, torch.tensor([[0, 1, 2]]))


def test_shape_errors_name_the_argument():
    with pytest.raises(ValueError, match="v_pos"):
        SurfaceSampler(torch.zeros(3, 2), torch.tensor([[0, 1, 2]]))
    with pytest.raises(ValueError, match="t_pos_idx"):
        SurfaceSampler(torch.eye(3), torch.tensor([0, 1, 2]))


def test_float64_positions_are_sampled_as_float32():
    s = SurfaceSampler(torch.eye(3, dtype=torch.float64), torch.tensor([[0, 1, 2]]))
    assert s.points(*s.sample(3, gen())).dtype == torch.float32
