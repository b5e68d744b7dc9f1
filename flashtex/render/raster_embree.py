"""The Embree backend: ray casting through trimesh's Embree binding (CPU, float32 BVH), when installed.

The BVH of a mesh is built once and kept by :class:`MeshRaycaster`, a small cache keyed by the
mesh's content. Embree is optional: without ``embreex`` the torch rasteriser answers.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict

import numpy as np
import torch

from ..core.checks import check_shape
from .cameras import Cameras
from .visibility import Visibility, _as_numpy


def _embree_importable() -> bool:
    try:
        import trimesh.ray.ray_pyembree  # noqa: F401
    except ImportError:
        return False
    return True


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


class RayBlocker:
    """What blocks the way from surface points along given directions, by casting rays: the exact
    answer to :meth:`flashtex.render.occlusion.ShadowMaps.along` (first hits, any direction), on
    the CPU only (points on another device are refused).

    Args:
        v_pos: (V, 3) float vertex positions; t_pos_idx: (F, 3) indices.
        offset: how far rays start off the surface along its normal (world units).
    """

    def __init__(self, v_pos, t_pos_idx, offset: float = 2e-3) -> None:
        self.caster = MeshRaycaster.cached(v_pos, t_pos_idx)
        self.offset = float(offset)

    def along(
        self, points: torch.Tensor, normals: torch.Tensor, dirs: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(free, hit)``: (P, K) float32, 1 where the ray from each point along each of its K
        directions ``dirs`` (P, K, 3) escapes (0 below the point's horizon), and (P, K, 3) the
        first surface it hits (the point itself where it escapes). Points and normals (P, 3)."""
        check_shape("points", points, ("P", 3))
        check_shape("normals", normals, (points.shape[0], 3))
        check_shape("dirs", dirs, (points.shape[0], "K", 3))
        if points.device.type != "cpu":
            raise ValueError(f"RayBlocker casts rays on the CPU; got points on {points.device}")
        p, k = dirs.shape[:2]
        start = (points + normals * self.offset)[:, None].expand(p, k, 3).reshape(-1, 3).detach()
        # A CPU-only path (blocker_for picks it for meshes on the CPU): these reads wait for nothing.
        tri, ray, loc = self.caster._intersector.intersects_id(
            start.double().numpy(), dirs.reshape(-1, 3).detach().double().numpy(),
            multiple_hits=False, return_locations=True,
        )  # fmt: skip
        ray = torch.from_numpy(ray)
        free = torch.ones(p * k, dtype=torch.float32, device=points.device)
        free[ray] = 0.0
        hit = start.clone()
        hit[ray] = torch.from_numpy(loc).to(hit.dtype)
        above = ((normals[:, None] * dirs).sum(-1) > 0).reshape(-1)
        return (free * above).reshape(p, k), hit.reshape(p, k, 3)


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
