"""Primary visibility of a fixed mesh: which triangle every pixel centre sees, and where.

Conventions (those of :mod:`flashtex.render.cameras`, pinned by ``tests/flashtex/test_raster.py``):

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

import torch

from ..core.checks import check_range
from .cameras import Cameras
from .raster_embree import _embree_importable, _rasterize_embree
from .raster_nvdiffrast import _import_nvdiffrast, _rasterize_nvdiffrast
from .raster_torch import _rasterize_torch
from .visibility import MAX_RESOLUTION, Visibility, check_mesh

BACKENDS = ("auto", "nvdiffrast", "embree", "torch")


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
        cameras: N cameras (:class:`flashtex.render.cameras.Cameras`), on any device.
        height, width: image size in pixels, in [1, 16384].
        backend: one of ``"auto"``, ``"nvdiffrast"``, ``"embree"``, ``"torch"``. ``"auto"``
            takes nvdiffrast for CUDA tensors when it imports, else torch (faster than Embree on
            CPU in bench/bench_raster.py).
        validate: check the mesh (:func:`check_mesh`) first. That reads values back from the
            device, so a caller that checked the mesh once (:class:`flashtex.render.gbuffer.RenderMesh`)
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
        >>> from flashtex.render.cameras import orbit_cameras
        >>> v = torch.tensor([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
        >>> vis = rasterize(v, torch.tensor([[0, 1, 2]]), orbit_cameras([0.0], [0.0]), 8, 8, "torch")
        >>> vis.face.shape, int(vis.face[0, 4, 4]), round(float(vis.depth[0, 4, 4]), 3)
        (torch.Size([1, 8, 8]), 0, 5.0)
    """
    if validate:
        check_mesh(v_pos, t_pos_idx)
    if not isinstance(cameras, Cameras):
        raise TypeError(f"cameras must be a flashtex.render.cameras.Cameras. Got {type(cameras).__name__}")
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
