import math

import numpy as np
import pytest
import torch
import trimesh

from flashtex.mesh.normalize import normalize_mesh
from flashtex.render.cameras import canonical_cameras, orbit_cameras
from flashtex.render.raster import available_backends, rasterize
from flashtex.render.raster_embree import MeshRaycaster
from flashtex.render.raster_torch import _raster_view, _rasterize_torch
from flashtex.render.visibility import Visibility, downsample, interpolate

HAS_EMBREE = "embree" in available_backends()
HAS_NVDIFFRAST = "nvdiffrast" in available_backends()
CPU_BACKENDS = [b for b in ("embree", "torch") if b in available_backends()]
SIZE = 256


def as_torch(tm: trimesh.Trimesh) -> tuple[torch.Tensor, torch.Tensor]:
    v, _ = normalize_mesh(np.asarray(tm.vertices))
    return torch.from_numpy(v), torch.from_numpy(np.asarray(tm.faces, dtype=np.int64))


def tilted_torus() -> trimesh.Trimesh:
    """A torus turned so that every canonical view sees it fold over itself (self-occlusion)."""
    tm = trimesh.creation.torus(1.0, 0.4, major_sections=96, minor_sections=48)
    tm.apply_transform(trimesh.transformations.rotation_matrix(math.radians(60), [1, 0, 0]))
    tm.apply_transform(trimesh.transformations.rotation_matrix(math.radians(20), [0, 1, 0]))
    return tm


@pytest.fixture(scope="module")
def torus():
    return as_torch(tilted_torus())


@pytest.fixture(scope="module")
def torus_vis(torus):
    v, t = torus
    cams = canonical_cameras()
    return {b: rasterize(v, t, cams, SIZE, SIZE, backend=b) for b in CPU_BACKENDS}


def pixel_centres(height: int, width: int) -> torch.Tensor:
    """(H, W, 2) pixel centres (x = column + 0.5, y = row + 0.5)."""
    i, j = torch.meshgrid(torch.arange(height) + 0.5, torch.arange(width) + 0.5, indexing="ij")
    return torch.stack([j, i], dim=-1).double()


def test_available_backends_always_has_torch():
    backends = available_backends()
    assert "torch" in backends and set(backends) <= {"nvdiffrast", "embree", "torch"}


def test_output_shapes_and_dtypes(torus_vis):
    for vis in torus_vis.values():
        assert vis.face.shape == (4, SIZE, SIZE) and vis.face.dtype == torch.int64
        assert vis.bary.shape == (4, SIZE, SIZE, 3) and vis.bary.dtype == torch.float32
        assert vis.depth.shape == (4, SIZE, SIZE) and vis.depth.dtype == torch.float32
        m = vis.mask()
        assert m.dtype == torch.bool and 0.05 < m.float().mean() < 0.6
        assert (vis.face[~m] == -1).all() and (vis.bary[~m] == 0).all() and (vis.depth[~m] == 0).all()


@pytest.mark.skipif(not HAS_EMBREE, reason="embreex is not installed")
def test_embree_and_torch_agree(torus_vis):
    a, b = torus_vis["embree"], torus_vis["torch"]
    either = a.mask() | b.mask()
    same = (a.face == b.face) & a.mask()
    assert same.sum() / either.sum() >= 0.999
    assert (a.mask() == b.mask()).float().mean() >= 0.999
    assert (a.depth - b.depth)[same].abs().max() < 1e-3
    assert (a.bary - b.bary)[same].abs().max() < 1e-2  # slivers seen edge-on amplify round-off


@pytest.mark.skipif(not HAS_NVDIFFRAST, reason="nvdiffrast (and CUDA) not available")
@pytest.mark.parametrize("other", ["torch", "nvdiffrast"])
def test_cuda_backends_agree_with_cpu_torch(torus, torus_vis, other):
    v, t = torus
    a = torus_vis["torch"]
    b = rasterize(v.cuda(), t.cuda(), canonical_cameras(), SIZE, SIZE, backend=other)
    bf, bd = b.face.cpu(), b.depth.cpu()
    either = a.mask() | (bf >= 0)
    same = (a.face == bf) & a.mask()
    assert same.sum() / either.sum() >= 0.999
    assert (a.mask() == (bf >= 0)).float().mean() >= 0.999
    assert (a.depth - bd)[same].abs().max() < 1e-3


def test_auto_picks_torch_on_cpu(torus, torus_vis):
    v, t = torus
    auto = rasterize(v, t, canonical_cameras(), SIZE, SIZE)
    assert torch.equal(auto.face, torus_vis["torch"].face)


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_barycentrics_are_convex_weights(torus_vis, backend):
    vis = torus_vis[backend]
    b = vis.bary[vis.mask()]
    assert (b >= 0).all() and (b <= 1).all()
    torch.testing.assert_close(b.sum(-1), torch.ones(len(b)), atol=1e-5, rtol=0)


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_depth_matches_analytic_sphere(backend):
    """The icosphere lies between the unit sphere and the sphere through its closest face plane,
    so along each ray the hit must lie between the two analytic intersections."""
    tm = trimesh.creation.icosphere(subdivisions=5, radius=1.0)
    v = torch.from_numpy(np.asarray(tm.vertices, dtype=np.float32))
    t = torch.from_numpy(np.asarray(tm.faces, dtype=np.int64))
    tri = np.asarray(tm.vertices)[np.asarray(tm.faces)]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    inner = float(np.abs(np.einsum("fi,fi->f", normal, tri[:, 0])).min())
    assert 0.999 < inner < 1.0  # tessellation error (sagitta) under 1e-3

    cams = orbit_cameras([0.0, 130.0], [0.0, 35.0], distance=5.0)
    vis = rasterize(v, t, cams, 128, 128, backend=backend)
    origins, dirs = (x.double() for x in cams.rays(128, 128))
    od = -(origins * dirs).sum(-1)  # distance to the closest approach to the centre
    b2 = (origins * origins).sum(-1) - od**2
    well_inside = b2 < 0.9**2
    assert (vis.mask() == (b2 < 1.0))[b2 < 0.98**2].all() and well_inside.sum() > 5000
    cos_axis = (dirs * cams.forward().double()[:, None, None]).sum(-1)
    t_outer = od - torch.sqrt((1.0 - b2).clamp(min=0))
    t_inner = od - torch.sqrt((inner**2 - b2).clamp(min=0))
    t_hit = vis.depth.double() / cos_axis
    m = well_inside
    assert (t_hit[m] >= t_outer[m] - 2e-5).all() and (t_hit[m] <= t_inner[m] + 2e-5).all()
    assert (t_inner - t_outer)[m].max() < 1e-3  # the bound is tight


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_interpolated_positions_reproject_to_pixel_centres(torus, torus_vis, backend):
    v, t = torus
    vis = torus_vis[backend]
    cams = canonical_cameras()
    pos = interpolate(v.double(), t, vis)
    assert pos.shape == (4, SIZE, SIZE, 3) and pos.dtype == torch.float64
    xy, depth = cams.project(pos.reshape(4, -1, 3).float(), SIZE, SIZE)
    m = vis.mask()
    err = (xy.reshape(4, SIZE, SIZE, 2).double() - pixel_centres(SIZE, SIZE))[m].norm(dim=-1)
    assert err.max() < 1e-2
    torch.testing.assert_close(depth.reshape(4, SIZE, SIZE)[m], vis.depth[m], atol=1e-4, rtol=0)
    assert (pos[~m] == 0).all()


def test_interpolate_gradients_reach_only_visible_vertices(torus, torus_vis):
    v, t = torus
    full = torus_vis["torch"]
    vis = Visibility(full.face[:1], full.bary[:1], full.depth[:1])  # the front view alone
    attr = torch.randn(v.shape[0], 2, requires_grad=True)
    interpolate(attr, t, vis).sum().backward()
    nonzero = attr.grad.abs().sum(1) > 0
    visible = torch.zeros(v.shape[0], dtype=torch.bool)
    visible[t[vis.face[vis.mask()]].reshape(-1)] = True
    assert not (nonzero & ~visible).any()
    assert nonzero[visible].float().mean() > 0.99
    assert 0.1 < visible.float().mean() < 0.95


def test_interpolate_gradcheck():
    v = torch.tensor([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0], [2.0, 2.0, 0.0]])
    t = torch.tensor([[0, 1, 2], [1, 3, 2]])
    vis = rasterize(v, t, orbit_cameras([0.0], [0.0]), 6, 6, backend="torch")
    attr = torch.randn(4, 2, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a: interpolate(a, t, vis), (attr,))


def axis_scene(near_first: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """A small triangle at z = +0.5 around the +Z axis and a big one at z = -0.5 behind it,
    plus a marker triangle up and to the right (+X, +Y) at z = +0.5."""
    small = [[-0.2, -0.2, 0.5], [0.2, -0.2, 0.5], [0.0, 0.25, 0.5]]
    big = [[-0.8, -0.8, -0.5], [0.8, -0.8, -0.5], [0.0, 0.9, -0.5]]
    marker = [[0.9, 0.9, 0.5], [1.0, 0.9, 0.5], [0.95, 1.0, 0.5]]
    tris = [small, big, marker] if near_first else [big, small, marker]
    v = torch.tensor(tris, dtype=torch.float32).reshape(-1, 3)
    return v, torch.arange(9).reshape(3, 3)


@pytest.mark.parametrize("backend", CPU_BACKENDS)
@pytest.mark.parametrize("near_first", [True, False])
def test_nearer_triangle_wins_and_image_orientation(backend, near_first):
    v, t = axis_scene(near_first)
    small, big, marker = (0, 1, 2) if near_first else (1, 0, 2)
    cams = canonical_cameras()[:2]  # front (camera on +Z), back (camera on -Z)
    vis = rasterize(v, t, cams, 64, 64, backend=backend)
    centre = vis.face[:, 31:33, 31:33]
    assert (centre[0] == small).all() and (centre[1] == big).all()
    torch.testing.assert_close(vis.depth[0, 31:33, 31:33], torch.full((2, 2), 4.5), atol=1e-4, rtol=0)
    torch.testing.assert_close(vis.depth[1, 31:33, 31:33], torch.full((2, 2), 4.5), atol=1e-4, rtol=0)
    # Front view: +X is right, +Y is up (row 0 at the top).
    rows, cols = torch.nonzero(vis.face[0] == marker, as_tuple=True)
    assert len(rows) > 0 and (cols > 32).all() and (rows < 32).all()
    # Back view: the marker hides behind nothing but is mirrored to the left (+X is on the left).
    rows, cols = torch.nonzero(vis.face[1] == marker, as_tuple=True)
    assert len(rows) > 0 and (cols < 32).all() and (rows < 32).all()


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_winding_does_not_matter(torus, torus_vis, backend):
    v, t = torus
    flipped = rasterize(v, t.flip(1), canonical_cameras(), SIZE, SIZE, backend=backend)
    ref = torus_vis[backend]
    assert (flipped.face == ref.face).float().mean() > 0.999
    torch.testing.assert_close(flipped.bary.flip(-1)[ref.mask()], ref.bary[ref.mask()], atol=1e-4, rtol=0)


def test_shared_edges_have_no_cracks_and_no_double_cover():
    """A grid whose vertices sit exactly on pixel centres and edges: every centre on a shared
    edge or vertex belongs to exactly one triangle."""
    h = w = 12
    g = torch.arange(0.0, 12.5, 1.5)
    xs, ys = torch.meshgrid(g, g, indexing="xy")
    xy = torch.stack([xs.reshape(-1), ys.reshape(-1)], 1).double()
    n = len(g)
    quads = [
        (r * n + c, r * n + c + 1, (r + 1) * n + c + 1, (r + 1) * n + c)
        for r in range(n - 1)
        for c in range(n - 1)
    ]
    tris = []
    for k, (a, b, c, d) in enumerate(quads):  # alternate diagonals and windings
        tris += [(a, b, c), (a, d, c)] if k % 2 else [(a, b, d), (b, c, d)]
    t_pos_idx = torch.tensor(tris)
    z = torch.full((len(xy),), 2.0, dtype=torch.float64)
    cover = torch.zeros(h, w, dtype=torch.int64)
    for f in range(len(tris)):
        face, bary, depth = torch.full((h, w), -1), torch.zeros(h, w, 3), torch.zeros(h, w)
        _raster_view(xy, z, t_pos_idx[f : f + 1], face, bary, depth, 1 << 10)
        cover += (face >= 0).long()
    assert (cover == 1).all()


def test_chunking_gives_the_same_result(torus):
    v, t = torus
    cams = canonical_cameras()[2:]
    a = _rasterize_torch(v, t, cams, 96, 96)
    b = _rasterize_torch(v, t, cams, 96, 96, max_candidates=777)
    assert torch.equal(a.face, b.face) and torch.equal(a.bary, b.bary) and torch.equal(a.depth, b.depth)


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_mesh_out_of_view_or_behind_the_camera_is_empty(backend):
    v = torch.tensor([[-1.0, -1.0, 6.0], [1.0, -1.0, 6.0], [0.0, 1.0, 6.0], [9.0, 0.0, 0.0]])
    t = torch.tensor([[0, 1, 2], [3, 3, 3]])  # behind the front camera; a degenerate triangle
    vis = rasterize(v, t, canonical_cameras()[:1], 16, 16, backend=backend)
    assert not vis.mask().any()
    empty = rasterize(v, torch.zeros(0, 3, dtype=torch.int64), canonical_cameras(), 8, 8, backend=backend)
    assert empty.face.shape == (4, 8, 8) and not empty.mask().any()


@pytest.mark.skipif(not HAS_EMBREE, reason="embreex is not installed")
def test_embree_bvh_is_cached_by_content(torus):
    v, t = torus
    a = MeshRaycaster.cached(v, t)
    assert MeshRaycaster.cached(v.clone(), t.clone()) is a
    assert MeshRaycaster.cached(v * 0.5, t) is not a


def test_downsample_box_filters():
    img = torch.arange(16.0).reshape(1, 4, 4, 1)
    out = downsample(img, 2)
    assert out.shape == (1, 2, 2, 1)
    torch.testing.assert_close(out[0, :, :, 0], torch.tensor([[2.5, 4.5], [10.5, 12.5]]))
    assert torch.equal(downsample(img, 1), img)
    with pytest.raises(ValueError, match="multiples of factor 3. Got 4 x 4"):
        downsample(img, 3)
    with pytest.raises(ValueError, match="factor must be an integer >= 1. Got 0"):
        downsample(img, 0)
    with pytest.raises(TypeError, match="image must be a float tensor"):
        downsample(img.long(), 2)


def test_supersampled_coverage_is_fractional():
    v = torch.tensor([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    vis = rasterize(v, torch.tensor([[0, 1, 2]]), canonical_cameras()[:1], 64, 64, backend="torch")
    cover = downsample(vis.mask().float()[..., None], 4)[..., 0]
    assert cover.shape == (1, 16, 16)
    assert ((cover > 0) & (cover < 1)).any() and (cover == 1).any()


def test_errors_name_the_argument():
    v = torch.zeros(4, 3)
    t = torch.tensor([[0, 1, 2]])
    cams = canonical_cameras()
    choices = r"\['auto', 'nvdiffrast', 'embree', 'torch'\]"
    with pytest.raises(ValueError, match=rf"backend must be one of {choices}. Got 'opengl'"):
        rasterize(v, t, cams, 8, 8, backend="opengl")
    with pytest.raises(ValueError, match=r"v_pos must have shape \(V, 3\). Got \(4, 2\)"):
        rasterize(torch.zeros(4, 2), t, cams, 8, 8)
    with pytest.raises(ValueError, match=r"t_pos_idx must have shape \(F, 3\). Got \(3,\)"):
        rasterize(v, t[0], cams, 8, 8)
    with pytest.raises(ValueError, match=r"t_pos_idx must index the 4 vertices of v_pos. Got .*\[0, 7\]"):
        rasterize(v, torch.tensor([[0, 1, 7]]), cams, 8, 8)
    with pytest.raises(TypeError, match="t_pos_idx must be an integer tensor"):
        rasterize(v, t.float(), cams, 8, 8)
    with pytest.raises(TypeError, match="v_pos must be a float tensor"):
        rasterize(v.long(), t, cams, 8, 8)
    with pytest.raises(ValueError, match="v_pos holds NaN"):
        rasterize(torch.full((4, 3), float("nan")), t, cams, 8, 8)
    with pytest.raises(ValueError, match=r"height must be in \[1, 16384\]. Got 0"):
        rasterize(v, t, cams, 0, 8)
    with pytest.raises(TypeError, match="cameras must be a flashtex.render.cameras.Cameras"):
        rasterize(v, t, "front", 8, 8)
    with pytest.raises(ValueError, match=r"attr must have shape \(V, C\)"):
        interpolate(torch.zeros(4), t, rasterize(v, t, cams, 8, 8, backend="torch"))


@pytest.mark.skipif(HAS_NVDIFFRAST, reason="nvdiffrast is available here")
def test_nvdiffrast_unavailable_says_why():
    v, t = torch.zeros(3, 3), torch.tensor([[0, 1, 2]])
    with pytest.raises(ValueError, match="'nvdiffrast' needs the nvdiffrast package and CUDA tensors"):
        rasterize(v, t, canonical_cameras(), 8, 8, backend="nvdiffrast")


def test_visibility_mask():
    vis = Visibility(torch.tensor([[[-1, 0, 3]]]), torch.zeros(1, 1, 3, 3), torch.zeros(1, 1, 3))
    assert vis.mask().tolist() == [[[False, True, True]]]
