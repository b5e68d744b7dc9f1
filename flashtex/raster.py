"""Primary visibility of a fixed mesh: which triangle every pixel centre sees, and where.

Conventions (those of :mod:`flashtex.cameras`, pinned by ``tests/flashtex/test_raster.py``):

* Images are ``(N, H, W)`` per camera, origin at the top-left, rows going down; pixel (row i,
  column j) is sampled at its centre ``(j + 0.5, i + 0.5)``, exactly where :meth:`Cameras.rays`
  shoots and where :meth:`Cameras.project` lands. One sample per pixel: for anti-aliasing render
  at ``s`` times the resolution, shade, then :func:`downsample` by ``s``.
* ``face`` is the triangle index into ``t_pos_idx`` (-1 where no surface); ``bary`` are the
  perspective-correct barycentrics of the surface point, the weights of the triangle's vertices
  ``t_pos_idx[face, 0..2]`` in that order (what :func:`interpolate` uses); ``depth`` is the distance
  along the camera's viewing axis, ``-z`` in camera space (not the distance along the ray).
* Back faces are not culled: meshes may be open or have inverted winding, and the nearest
  surface wins whatever its orientation.

Backends (:func:`available_backends`), all giving the same answer up to float round-off at
triangle edges:

* ``"nvdiffrast"``: CUDA hardware-style rasteriser, used when ``nvdiffrast.torch`` imports and the
  tensors are on CUDA. Triangles crossing the near plane are clipped.
* ``"embree"``: Intel Embree ray casting through trimesh (CPU, float32 BVH). The BVH of a mesh is
  built once and kept by :class:`MeshRaycaster` (a small cache keyed by the mesh's content).
* ``"torch"``: a vectorised rasteriser in plain torch (CPU or CUDA), the reference. Edge
  functions are evaluated so that two triangles sharing an edge get exactly opposite values, and
  a pixel centre exactly on an edge belongs to one side only (a fixed rule on the edge's inward
  normal), so closed meshes have no cracks and no doubly covered pixels. Triangles with a
  vertex closer than :data:`NEAR_DEPTH` to a camera (or behind it) are dropped for that camera
  rather than clipped: orbit cameras stay well outside the unit-size mesh.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import torch

from .cameras import Cameras
from .checks import check_finite, check_range, check_shape

BACKENDS = ("auto", "nvdiffrast", "embree", "torch")
NEAR_DEPTH = 1e-3
MAX_RESOLUTION = 16384
_KEY_EMPTY = torch.iinfo(torch.int64).max


@dataclass(frozen=True)
class Visibility:
    """What each pixel centre of N views sees (conventions in the module docstring).

    Attributes:
        face: (N, H, W) int64 triangle index, -1 where no surface.
        bary: (N, H, W, 3) float32 perspective-correct barycentrics of the pixel centre in that
            triangle, in [0, 1] and summing to 1 on the surface, 0 in the background.
        depth: (N, H, W) float32 depth along each camera's viewing axis (``-z_cam``), 0 in the
            background.
    """

    face: torch.Tensor
    bary: torch.Tensor
    depth: torch.Tensor

    def mask(self) -> torch.Tensor:
        """(N, H, W) bool, True where a surface is seen."""
        return self.face >= 0


def available_backends() -> list[str]:
    """The backends that can run here: ``"auto"`` takes ``"nvdiffrast"`` on CUDA, else ``"torch"``.

    ``"nvdiffrast"`` is listed when ``nvdiffrast.torch`` imports and CUDA is available; it still
    needs CUDA tensors. ``"embree"`` is listed when trimesh's Embree ray caster imports.
    """
    found = []
    if torch.cuda.is_available() and _import_nvdiffrast() is not None:
        found.append("nvdiffrast")
    found.append("torch")
    if _embree_importable():
        found.append("embree")
    return found


def rasterize(
    v_pos: torch.Tensor,
    t_pos_idx: torch.Tensor,
    cameras: Cameras,
    height: int,
    width: int,
    backend: str = "auto",
    validate: bool = True,
) -> Visibility:
    """Find the nearest triangle, its barycentrics and depth at every pixel centre of each view.

    Args:
        v_pos: (V, 3) float world vertex positions (float32 is used), finite.
        t_pos_idx: (F, 3) integer vertex indices per triangle, in [0, V). Winding does not matter.
        cameras: N cameras (:class:`flashtex.cameras.Cameras`), on any device.
        height, width: image size in pixels, in [1, 16384].
        backend: one of ``"auto"``, ``"nvdiffrast"``, ``"embree"``, ``"torch"``. ``"auto"``
            takes nvdiffrast for CUDA tensors when it imports, else torch (faster than Embree on
            CPU in bench/bench_raster.py).
        validate: check the mesh (:func:`check_mesh`) first. That reads values back from the
            device, so a caller that checked the mesh once (:class:`flashtex.render.RenderMesh`)
            passes False on every later call.

    Returns:
        The :class:`Visibility`, its tensors on ``v_pos``'s device. Back faces are kept; the torch
        backend drops a triangle for a camera when a vertex is nearer than :data:`NEAR_DEPTH`.

    Raises:
        TypeError: if ``v_pos`` is not floating point, ``t_pos_idx`` not integer, or ``cameras`` not
            :class:`Cameras`.
        ValueError: on wrong shapes, indices out of range, NaN positions, a size out of range,
            an unknown backend, or a backend that cannot run here.

    Example:
        >>> from flashtex.cameras import orbit_cameras
        >>> v = torch.tensor([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
        >>> vis = rasterize(v, torch.tensor([[0, 1, 2]]), orbit_cameras([0.0], [0.0]), 8, 8, "torch")
        >>> vis.face.shape, int(vis.face[0, 4, 4]), round(float(vis.depth[0, 4, 4]), 3)
        (torch.Size([1, 8, 8]), 0, 5.0)
    """
    if validate:
        check_mesh(v_pos, t_pos_idx)
    if not isinstance(cameras, Cameras):
        raise TypeError(f"cameras must be a flashtex.cameras.Cameras. Got {type(cameras).__name__}")
    check_range("height", height, 1, MAX_RESOLUTION)
    check_range("width", width, 1, MAX_RESOLUTION)
    height, width = int(height), int(width)
    chosen = _choose_backend(backend, v_pos.device)
    v_pos = v_pos.detach().to(torch.float32)
    t_pos_idx = t_pos_idx.detach().to(torch.int64)
    if chosen == "nvdiffrast":
        return _rasterize_nvdiffrast(v_pos, t_pos_idx, cameras, height, width)
    if chosen == "embree":
        return _rasterize_embree(v_pos, t_pos_idx, cameras, height, width)
    return _rasterize_torch(v_pos, t_pos_idx, cameras, height, width)


def interpolate(attr: torch.Tensor, t_pos_idx: torch.Tensor, vis: Visibility) -> torch.Tensor:
    """Interpolate per-vertex attributes at every pixel: ``sum_k bary_k * attr[t_pos_idx[face, k]]``.

    Differentiable with respect to ``attr`` (a gather and a weighted sum); the background is 0.

    Args:
        attr: (V, C) float per-vertex attribute (positions, normals, UVs, ...).
        t_pos_idx: (F, 3) integer indices, the ones ``vis`` was rasterised with.
        vis: the :class:`Visibility` of N views.

    Returns:
        (N, H, W, C) tensor of ``attr``'s dtype on ``vis``'s device.

    Raises:
        ValueError: on wrong shapes.

    Example:
        >>> bary = torch.tensor([[[[0.25, 0.25, 0.5]]]])
        >>> vis = Visibility(torch.zeros(1, 1, 1, dtype=torch.int64), bary, torch.ones(1, 1, 1))
        >>> interpolate(torch.tensor([[0.0], [4.0], [8.0]]), torch.tensor([[0, 1, 2]]), vis)
        tensor([[[[5.]]]])
    """
    check_shape("attr", attr, ("V", "C"))
    check_shape("t_pos_idx", t_pos_idx, ("F", 3))
    check_shape("vis.bary", vis.bary, (*vis.face.shape, 3))
    mask = vis.mask()
    corner = t_pos_idx.to(device=vis.face.device, dtype=torch.int64)[vis.face.clamp(min=0)]  # (N,H,W,3)
    values = attr.to(vis.face.device)[corner]  # (N, H, W, 3, C)
    out = (vis.bary.to(attr.dtype)[..., None] * values).sum(dim=-2)
    return torch.where(mask[..., None], out, torch.zeros((), dtype=out.dtype, device=out.device))


def downsample(image: torch.Tensor, factor: int) -> torch.Tensor:
    """Box-filter an image rendered at ``factor`` times the resolution: supersampling.

    Anti-aliasing recipe: ``rasterize`` at ``(H * s, W * s)``, shade every sample, then
    ``downsample(shaded, s)``; averaging a mask the same way gives fractional coverage.

    Args:
        image: (N, H * s, W * s, C) float image.
        factor: s >= 1; both image sizes must be multiples of it.

    Returns:
        (N, H, W, C) the mean of each s x s block.

    Raises:
        ValueError: on a bad shape or factor. TypeError: for a non-float image.

    Example:
        >>> downsample(torch.arange(4.0).reshape(1, 2, 2, 1), 2)
        tensor([[[[1.5000]]]])
    """
    check_shape("image", image, ("N", "H", "W", "C"))
    if not image.is_floating_point():
        raise TypeError(f"image must be a float tensor. Got {image.dtype}")
    if int(factor) != factor or factor < 1:
        raise ValueError(f"factor must be an integer >= 1. Got {factor}")
    s = int(factor)
    n, h, w, c = image.shape
    if h % s or w % s:
        raise ValueError(f"image height and width must be multiples of factor {s}. Got {h} x {w}")
    return image.reshape(n, h // s, s, w // s, s, c).mean(dim=(2, 4))


# ---------------------------------------------------------------------------------------------
# Checks and dispatch


def check_mesh(v_pos: torch.Tensor, t_pos_idx: torch.Tensor) -> None:
    """Check ``v_pos`` (V, 3) float, finite, and ``t_pos_idx`` (F, 3) integer indices in [0, V).

    Raises:
        TypeError: a wrong dtype. ValueError: a wrong shape, NaN/inf, or indices out of range.
    """
    check_shape("v_pos", v_pos, ("V", 3))
    check_shape("t_pos_idx", t_pos_idx, ("F", 3))
    if not v_pos.is_floating_point():
        raise TypeError(f"v_pos must be a float tensor. Got {v_pos.dtype}")
    if t_pos_idx.is_floating_point() or t_pos_idx.is_complex() or t_pos_idx.dtype == torch.bool:
        raise TypeError(f"t_pos_idx must be an integer tensor. Got {t_pos_idx.dtype}")
    check_finite("v_pos", v_pos)
    if t_pos_idx.numel():
        lo, hi = torch.stack([t_pos_idx.min(), t_pos_idx.max()]).tolist()  # one read-back
        if lo < 0 or hi >= v_pos.shape[0]:
            raise ValueError(
                f"t_pos_idx must index the {v_pos.shape[0]} vertices of v_pos. Got indices in [{lo}, {hi}]"
            )


def _choose_backend(backend: str, device: torch.device) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}. Got {backend!r}")
    on_cuda = device.type == "cuda"
    if backend == "auto":
        if on_cuda and _import_nvdiffrast() is not None:
            return "nvdiffrast"
        # On CPU the torch rasteriser beat Embree ray casting in bench/bench_raster.py (2 cores,
        # 100k faces, 4 x 512^2: 0.36 s against 0.55 s), so Embree is only used when asked for.
        return "torch"
    if backend == "nvdiffrast" and not (on_cuda and _import_nvdiffrast() is not None):
        raise ValueError(
            "backend 'nvdiffrast' needs the nvdiffrast package and CUDA tensors "
            f"(got tensors on {device.type}); available here: {available_backends()}"
        )
    if backend == "embree" and not _embree_importable():
        raise ValueError(
            "backend 'embree' needs the embreex package (pip install embreex); "
            f"available here: {available_backends()}"
        )
    return backend


def _import_nvdiffrast():
    try:
        import nvdiffrast.torch as dr
    except Exception:  # ImportError, or a broken CUDA extension build: then it is just absent
        return None
    return dr


def _embree_importable() -> bool:
    try:
        import trimesh.ray.ray_pyembree  # noqa: F401
    except ImportError:
        return False
    return True


def _empty_visibility(n: int, height: int, width: int, device: torch.device) -> tuple:
    face = torch.full((n, height, width), -1, dtype=torch.int64, device=device)
    bary = torch.zeros((n, height, width, 3), dtype=torch.float32, device=device)
    depth = torch.zeros((n, height, width), dtype=torch.float32, device=device)
    return face, bary, depth


# ---------------------------------------------------------------------------------------------
# torch backend


def _rasterize_torch(
    v_pos: torch.Tensor,
    t_pos_idx: torch.Tensor,
    cameras: Cameras,
    height: int,
    width: int,
    max_candidates: int = 1 << 18,
) -> Visibility:
    """Rasterise view by view with plain tensor ops (memory grows with F, not N * F)."""
    device = v_pos.device
    cams = cameras.to(device, torch.float64)
    face, bary, depth = _empty_visibility(len(cams), height, width, device)
    if t_pos_idx.shape[0] == 0:
        return Visibility(face, bary, depth)
    xy, z = cams.project(v_pos.double(), height, width)  # float64: per-vertex work, cheap
    for n in range(len(cams)):
        _raster_view(xy[n], z[n], t_pos_idx, face[n], bary[n], depth[n], max_candidates)
    return Visibility(face, bary, depth)


def _raster_view(
    xy: torch.Tensor,
    z: torch.Tensor,
    t_pos_idx: torch.Tensor,
    face_out: torch.Tensor,
    bary_out: torch.Tensor,
    depth_out: torch.Tensor,
    max_candidates: int,
) -> None:
    """Rasterise one view into ``face_out`` (H, W), ``bary_out`` (H, W, 3), ``depth_out`` (H, W).

    ``xy`` (V, 2) float64 are the projected vertices in pixels, ``z`` (V,) their depths. Each
    triangle tests the pixel centres of its clipped screen bounding box, ``max_candidates`` at a
    time. An inside centre makes the key ``depth_bits << 32 | face`` (the bits of a positive
    float32 sort like the floats) and ``scatter_reduce(amin)`` keeps the nearest per pixel, the
    lower face index on a tie. The winners' barycentrics and depth are recomputed in float64.
    """
    device = xy.device
    height, width = face_out.shape
    n_faces = t_pos_idx.shape[0]
    flat = t_pos_idx.reshape(-1)
    tri_xy = xy.index_select(0, flat).reshape(n_faces, 3, 2)
    tri_z = z.index_select(0, flat).reshape(n_faces, 3)
    p0, p1, p2 = tri_xy.unbind(dim=1)
    area = _cross2(p1 - p0, p2 - p0)  # twice the signed screen area
    orient = torch.sign(area)

    # Edge k is opposite vertex k. Its line is computed from its endpoints in a canonical order
    # (lexicographic on position), so a neighbour sharing the edge gets the exact negation.
    coef, own = [], []
    for a, b in ((p1, p2), (p2, p0), (p0, p1)):
        swap = (a[:, 0] > b[:, 0]) | ((a[:, 0] == b[:, 0]) & (a[:, 1] > b[:, 1]))
        lo = torch.where(swap[:, None], b, a)
        hi = torch.where(swap[:, None], a, b)
        # w(p) = ea x + eb y + ec = cross(hi - lo, p - lo), signed so the inside is positive.
        sign = torch.where(swap, -orient, orient)
        ea = (lo[:, 1] - hi[:, 1]) * sign
        eb = (hi[:, 0] - lo[:, 0]) * sign
        ec = -(ea * lo[:, 0] + eb * lo[:, 1])
        coef.append((ea, eb, ec))
        # A centre exactly on the edge goes to the side its inward normal (ea, eb) points to
        # by a fixed rule; the neighbour's normal is the negation, so exactly one side takes it.
        own.append((ea > 0) | ((ea == 0) & (eb > 0)))

    # Clipped bounding box in pixel indices: column j has its centre at x = j + 0.5.
    limit = float(max(height, width) + 2)
    bb_min = tri_xy.amin(dim=1).clamp(-2.0, limit)
    bb_max = tri_xy.amax(dim=1).clamp(-2.0, limit)
    col_lo = torch.ceil(bb_min[:, 0] - 0.5).clamp(min=0).long()
    col_hi = torch.floor(bb_max[:, 0] - 0.5).clamp(max=width - 1).long()
    row_lo = torch.ceil(bb_min[:, 1] - 0.5).clamp(min=0).long()
    row_hi = torch.floor(bb_max[:, 1] - 0.5).clamp(max=height - 1).long()
    box_w = (col_hi - col_lo + 1).clamp(min=0)
    box_h = (row_hi - row_lo + 1).clamp(min=0)
    # Triangles near or behind the camera are dropped (NEAR_DEPTH); edge-on ones cover nothing.
    usable = (tri_z.amin(dim=1) > NEAR_DEPTH) & (area.abs() > 1e-12) & torch.isfinite(area)
    counts = torch.where(usable, box_w * box_h, 0)
    keep = torch.nonzero(counts > 0).squeeze(1)
    if keep.numel() == 0:
        return

    # 1/depth is affine in screen space: 1/z(p) = sum_k w_k(p) / (|area| z_k). It is written
    # relative to the box's first pixel centre so that its float32 evaluation does not cancel.
    inv_area = 1.0 / area.abs()
    plane = [sum(coef[k][m] * inv_area / tri_z[:, k] for k in range(3)) for m in range(3)]
    plane[2] = plane[0] * (col_lo.double() + 0.5) + plane[1] * (row_lo.double() + 0.5) + plane[2]
    columns = [c for trio in coef for c in trio] + plane + [o.double() for o in own]
    # (M, 15) float32: 3 edges x (a, b, c), depth plane (p, q, r), 3 ownership flags.
    table = torch.stack(columns, dim=1).index_select(0, keep).to(torch.float32)
    counts = counts.index_select(0, keep)
    ends = torch.cumsum(counts, 0)
    starts = ends - counts
    origin = row_lo * width + col_lo
    # (M, 6) int64: box origin column and row, box width, first candidate, origin pixel, face.
    ints = torch.stack([col_lo[keep], row_lo[keep], box_w[keep], starts, origin[keep], keep], dim=1)

    zbuf = torch.full((height * width,), _KEY_EMPTY, dtype=torch.int64, device=device)
    total = int(ends[-1])
    step = max(int(max_candidates), 1)
    bounds = torch.searchsorted(ends, torch.arange(0, total, step, device=device), right=True).tolist()
    for c, k0 in enumerate(range(0, total, step)):
        k1 = min(k0 + step, total)
        first = bounds[c]
        last = bounds[c + 1] if c + 1 < len(bounds) else len(ends) - 1
        span = torch.arange(first, last + 1, device=device)
        n_here = ends[first : last + 1].clamp(max=k1) - starts[first : last + 1].clamp(min=k0)
        inst = torch.repeat_interleave(span, n_here)
        ii = ints.index_select(0, inst)
        local = torch.arange(k0, k1, device=device) - ii[:, 3]
        dy = local // ii[:, 2]
        dx = local - dy * ii[:, 2]
        fx = (ii[:, 0] + dx).to(torch.float32) + 0.5
        fy = (ii[:, 1] + dy).to(torch.float32) + 0.5
        tt = table.index_select(0, inst)
        inside = None
        for k in range(3):
            w = tt[:, 3 * k] * fx + tt[:, 3 * k + 1] * fy + tt[:, 3 * k + 2]
            ok = (w > 0) | ((w == 0) & (tt[:, 12 + k] > 0.5))
            inside = ok if inside is None else inside & ok
        sel = torch.nonzero(inside).squeeze(1)
        if sel.numel() == 0:
            continue
        dxs, dys, ts, iis = (x.index_select(0, sel) for x in (dx, dy, tt, ii))
        inv_z = ts[:, 9] * dxs.to(torch.float32) + ts[:, 10] * dys.to(torch.float32) + ts[:, 11]
        depth = 1.0 / inv_z.clamp(min=1e-30)
        key = (depth.view(torch.int32).to(torch.int64) << 32) | iis[:, 5]
        zbuf.scatter_reduce_(0, iis[:, 4] + dys * width + dxs, key, reduce="amin")

    hit = torch.nonzero(zbuf != _KEY_EMPTY).squeeze(1)
    win = zbuf.index_select(0, hit) & 0xFFFFFFFF
    p = torch.stack([(hit % width).double() + 0.5, (hit // width).double() + 0.5], dim=1)
    bary, depth = _perspective_bary(tri_xy.index_select(0, win), tri_z.index_select(0, win), p)
    face_out.view(-1)[hit] = win
    bary_out.view(-1, 3)[hit] = bary.to(torch.float32)
    depth_out.view(-1)[hit] = depth.to(torch.float32)


def _cross2(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _perspective_bary(tri_xy: torch.Tensor, tri_z: torch.Tensor, p: torch.Tensor) -> tuple:
    """Perspective-correct barycentrics and depth of screen points ``p`` (P, 2) in triangles
    ``tri_xy`` (P, 3, 2) with vertex depths ``tri_z`` (P, 3): screen weights divided by depth,
    renormalised; depth is the harmonic interpolation ``1 / sum_k(l_k / z_k)``.
    """
    q0, q1, q2 = tri_xy.unbind(dim=1)
    area = _cross2(q1 - q0, q2 - q0)
    screen = torch.stack([_cross2(q2 - q1, p - q1), _cross2(q0 - q2, p - q2), _cross2(q1 - q0, p - q0)], 1)
    screen = (screen / area[:, None]).clamp(0.0, 1.0)
    weighted = screen / tri_z
    bary = weighted / weighted.sum(dim=1, keepdim=True)
    depth = (bary * tri_z).sum(dim=1)
    return bary, depth


# ---------------------------------------------------------------------------------------------
# Embree backend


class MeshRaycaster:
    """Embree ray casting against one fixed mesh; the BVH is built once, in the constructor.

    :meth:`cached` keeps the few most recently used raycasters keyed by the mesh's content, so
    repeated :func:`rasterize` calls on one mesh do not rebuild the BVH.

    Args:
        v_pos: (V, 3) float vertex positions (tensor or array).
        t_pos_idx: (F, 3) integer vertex indices.

    Raises:
        ValueError: if embreex is not installed, or on wrong shapes.
    """

    CACHE_SIZE = 4
    _cache: OrderedDict = OrderedDict()
    _lock = threading.Lock()

    def __init__(self, v_pos, t_pos_idx) -> None:
        check_shape("v_pos", v_pos, ("V", 3))
        check_shape("t_pos_idx", t_pos_idx, ("F", 3))
        if not _embree_importable():
            raise ValueError("MeshRaycaster needs the embreex package (pip install embreex)")
        import trimesh
        from trimesh.ray.ray_pyembree import RayMeshIntersector

        self.v_pos = _as_numpy(v_pos, np.float64)
        self.t_pos_idx = _as_numpy(t_pos_idx, np.int64)
        self._mesh = trimesh.Trimesh(self.v_pos, self.t_pos_idx, process=False, validate=False)
        self._triangles = self.v_pos[self.t_pos_idx]  # (F, 3, 3)
        self._intersector = RayMeshIntersector(self._mesh)
        # Hit locations use the face planes: compute them now, with the BVH, not on first use.
        _ = self._mesh.face_normals, self._mesh.triangles
        # Casting one ray builds the Embree scene now rather than on the first real query.
        self._intersector.intersects_first(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))

    @classmethod
    def cached(cls, v_pos, t_pos_idx) -> MeshRaycaster:
        """The raycaster of this mesh from a small LRU cache keyed by content, built on a miss."""
        key = _fingerprint(_as_numpy(v_pos, np.float32), _as_numpy(t_pos_idx, np.int64))
        with cls._lock:
            found = cls._cache.get(key)
            if found is not None:
                cls._cache.move_to_end(key)
                return found
        made = cls(v_pos, t_pos_idx)
        with cls._lock:
            cls._cache[key] = made
            while len(cls._cache) > cls.CACHE_SIZE:
                cls._cache.popitem(last=False)
        return made

    def intersect(self, origins: np.ndarray, directions: np.ndarray) -> tuple:
        """First hit of each ray.

        Args:
            origins, directions: (R, 3) float ray origins and directions (need not be unit).

        Returns:
            ``(face, bary, points)``: (R,) int64 triangle index or -1, (R, 3) float64
            barycentrics of the hit point (0 on a miss), (R, 3) float64 hit points (0 on a miss).
        """
        from trimesh.triangles import points_to_barycentric

        check_shape("origins", origins, ("R", 3))
        check_shape("directions", directions, (origins.shape[0], 3))
        n = origins.shape[0]
        face = np.full(n, -1, dtype=np.int64)
        bary = np.zeros((n, 3))
        points = np.zeros((n, 3))
        tri, ray, loc = self._intersector.intersects_id(
            origins, directions, multiple_hits=False, return_locations=True
        )
        if len(ray):
            b = np.clip(points_to_barycentric(self._triangles[tri], loc), 0.0, 1.0)
            total = b.sum(axis=1, keepdims=True)
            ok = total[:, 0] > 0
            face[ray[ok]] = tri[ok]
            bary[ray[ok]] = b[ok] / total[ok]
            points[ray[ok]] = loc[ok]
        return face, bary, points


def _as_numpy(x, dtype) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.ascontiguousarray(x, dtype=dtype)


def _fingerprint(v_pos: np.ndarray, t_pos_idx: np.ndarray) -> tuple:
    digest = hashlib.blake2b(digest_size=16)
    digest.update(v_pos.tobytes())
    digest.update(t_pos_idx.tobytes())
    return v_pos.shape, t_pos_idx.shape, digest.hexdigest()


def _rasterize_embree(
    v_pos: torch.Tensor, t_pos_idx: torch.Tensor, cameras: Cameras, height: int, width: int
) -> Visibility:
    caster = MeshRaycaster.cached(v_pos, t_pos_idx)
    cams = cameras.to("cpu", torch.float32)
    origins, directions = cams.rays(height, width)
    n = len(cams)
    face, bary, points = caster.intersect(
        origins.reshape(-1, 3).double().numpy(), directions.reshape(-1, 3).double().numpy()
    )
    # Depth = -z of the hit point in camera space.
    w2c = cams.world_to_cam.double().numpy()
    points = points.reshape(n, -1, 3)
    depth = -(np.einsum("nj,npj->np", w2c[:, 2, :3], points) + w2c[:, 2, 3][:, None])
    face = face.reshape(n, height, width)
    depth = np.where(face >= 0, depth.reshape(n, height, width), 0.0)
    device = v_pos.device
    return Visibility(
        torch.from_numpy(face).to(device),
        torch.from_numpy(bary.reshape(n, height, width, 3).astype(np.float32)).to(device),
        torch.from_numpy(depth.astype(np.float32)).to(device),
    )


# ---------------------------------------------------------------------------------------------
# nvdiffrast backend

_NVDIFFRAST_CONTEXTS: dict = {}


def _rasterize_nvdiffrast(
    v_pos: torch.Tensor, t_pos_idx: torch.Tensor, cameras: Cameras, height: int, width: int
) -> Visibility:
    """nvdiffrast's CUDA rasteriser with OpenGL clip coordinates built from the cameras.

    nvdiffrast returns (u, v, z/w, triangle_id + 1) per pixel with image row 0 at the bottom
    (clip y = -1); ``u`` weights vertex 0, ``v`` vertex 1 and ``1 - u - v`` vertex 2.
    """
    dr = _import_nvdiffrast()
    device = v_pos.device
    ctx = _NVDIFFRAST_CONTEXTS.get(device)
    if ctx is None:
        ctx = _NVDIFFRAST_CONTEXTS.setdefault(device, dr.RasterizeCudaContext(device=device))
    cams = cameras.to(device, torch.float32)
    n = len(cams)
    homo = torch.cat([v_pos, torch.ones_like(v_pos[:, :1])], dim=1)
    v_cam = torch.einsum("nij,vj->nvi", cams.world_to_cam, homo)  # (N, V, 4)
    d = -v_cam[..., 2]
    # Near and far planes per camera around the mesh (near clipped at NEAR_DEPTH).
    near = (0.9 * d.amin(dim=1)).clamp(min=NEAR_DEPTH)
    far = torch.maximum(1.1 * d.amax(dim=1), near * 2.0)
    tan_half = torch.tan(torch.deg2rad(cams.fov_deg) * 0.5)
    proj = torch.zeros(n, 4, 4, dtype=torch.float32, device=device)
    proj[:, 0, 0] = 1.0 / (tan_half * (width / height))
    proj[:, 1, 1] = 1.0 / tan_half
    proj[:, 2, 2] = -(far + near) / (far - near)
    proj[:, 2, 3] = -2.0 * far * near / (far - near)
    proj[:, 3, 2] = -1.0
    clip = torch.einsum("nij,nvj->nvi", proj, v_cam).contiguous()
    tri = t_pos_idx.to(torch.int32).contiguous()
    rast, _ = dr.rasterize(ctx, clip, tri, resolution=[height, width])
    rast = rast.flip(1)  # row 0 at the top
    face = rast[..., 3].round().to(torch.int64) - 1
    on = face >= 0
    u, v = rast[..., 0], rast[..., 1]
    bary = torch.stack([u, v, 1.0 - u - v], dim=-1).clamp(0.0, 1.0)
    bary = bary / bary.sum(dim=-1, keepdim=True).clamp(min=1e-12)
    bary = torch.where(on[..., None], bary, 0.0)
    # Perspective-correct barycentrics interpolate camera depth exactly (it is affine on a face).
    corner_d = torch.gather(d, 1, t_pos_idx[face.clamp(min=0)].reshape(n, -1)).reshape(n, height, width, 3)
    depth = torch.where(on, (bary * corner_d).sum(dim=-1), 0.0)
    return Visibility(face, bary.to(torch.float32), depth.to(torch.float32))
