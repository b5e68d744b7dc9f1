"""Bake a material field into UV texture maps.

Each covered texel is mapped to its surface point (UV rasterisation), the field is evaluated
there, and the empty texels between UV islands are filled (a few rings of exact dilation, then
push-pull) so that bilinear filtering and mip-mapping never blend in a background colour.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import torch
import torch.nn.functional as F

from ..core.checks import check_choice, check_range, check_shape
from ..mesh.triangle_mesh import Mesh
from ..mesh.unwrap import unwrap_uv
from .field import MATERIAL_CHANNELS, MATERIAL_KEYS, MaterialField, check_material, field_on
from .uv_raster import rasterize_uv, uv_into_unit_tile, uv_layout_is_usable

UNWRAP_MODES = ("auto", "always", "never")


@dataclass(frozen=True)
class TextureMaps:
    """Baked PBR maps of one mesh, all (R, R, C) float32 numpy arrays, row 0 = v 0 (top).

    Attributes:
        albedo: (R, R, 3) linear base colour in [0, 1].
        roughness: (R, R, 1) in [0, 1].
        metallic: (R, R, 1) in [0, 1].
        normal: (R, R, 3) unit tangent-space normals (frame of :mod:`flashtex.mesh.tangents`).
        coverage: (R, R) bool, texels whose centre lies on the surface (the rest are gutter).
    """

    albedo: np.ndarray
    roughness: np.ndarray
    metallic: np.ndarray
    normal: np.ndarray
    coverage: np.ndarray

    @property
    def resolution(self) -> int:
        return int(self.albedo.shape[0])


@dataclass(frozen=True)
class BakedMesh:
    """A mesh with UVs and the maps baked onto them: what the glTF export writes."""

    mesh: Mesh
    maps: TextureMaps


def ensure_uv(mesh: Mesh, mode: str = "auto", resolution: int = 2048, faces_per_part: int = 8000) -> Mesh:
    """Return ``mesh`` with a usable UV layout, unwrapping with xatlas when needed.

    Args:
        mesh: the mesh.
        mode: ``"auto"`` keeps the file's UVs when usable (finite, in one unit tile, which is
            moved to [0, 1], < 2% of texels shared by two triangles) and unwraps otherwise;
            ``"always"`` unwraps anew; ``"never"`` requires the file's UVs.
        resolution: texture size the unwrap packs charts for.
        faces_per_part: see :func:`flashtex.mesh.unwrap.unwrap_uv` (0 = chart the whole mesh at once).

    Raises:
        ValueError: ``mode="never"`` and the mesh has no usable UVs.
        flashtex.mesh.unwrap.UnwrapError: xatlas failed.
    """
    check_choice("mode", mode, UNWRAP_MODES)
    if mesh.v_uv is not None and mode != "always":
        moved = uv_into_unit_tile(mesh.v_uv)
        if moved is not mesh.v_uv:
            mesh = replace(mesh, v_uv=moved, uv_source=f"{mesh.uv_source}, moved into the 0..1 tile")
    usable = mesh.v_uv is not None and uv_layout_is_usable(mesh.v_uv, mesh.t_pos_idx)
    if mode == "never" and not usable:
        if mesh.v_uv is None:
            why = "has no UVs"
        elif not np.isfinite(mesh.v_uv).all():
            why = "has NaN or infinite UVs"
        elif mesh.v_uv.min() < -1e-4 or mesh.v_uv.max() > 1 + 1e-4:
            why = "has UVs spanning several tiles (a repeating layout)"
        else:
            why = "has overlapping UVs (mirrored or stacked charts) or UVs of no area"
        raise ValueError(
            f"the mesh {why}, which cannot hold a baked texture; use mode='auto' or 'always' to unwrap it"
        )
    if usable and mode != "always":
        return mesh
    return unwrap_uv(
        mesh, resolution=resolution, padding=max(2, resolution // 512), faces_per_part=faces_per_part
    )


def bake_field(
    mesh: Mesh,
    field: MaterialField,
    resolution: int = 2048,
    chunk: int = 1 << 18,
    device: str | torch.device | None = None,
    on_step: Callable[[int, int], None] | None = None,
) -> TextureMaps:
    """Evaluate ``field`` at the surface point of every texel of ``mesh``'s UV layout.

    Args:
        mesh: a mesh with ``v_uv`` (see :func:`ensure_uv`).
        field: a material field (see :mod:`flashtex.texture.field`), evaluated without gradients.
        resolution: R in [512, 4096]; maps are R x R.
        chunk: points per field call.
        device: where the field runs (default: the device of its parameters, else CPU); a
            module elsewhere is copied there (:func:`flashtex.texture.field.field_on`). The maps are
            assembled and their gutters filled on the CPU.
        on_step: called as ``on_step(done, total)`` after each chunk (progress, interrupts).

    Returns:
        The :class:`TextureMaps`, gutters filled.

    Raises:
        ValueError: no UVs, a resolution out of range, or a field returning wrong shapes.
    """
    if mesh.v_uv is None:
        raise ValueError("the mesh has no UVs; call ensure_uv first")
    check_range("resolution", resolution, 512, 4096)
    if device is None:
        params = list(field.parameters()) if isinstance(field, torch.nn.Module) else []
        device = params[0].device if params else "cpu"
    field = field_on(field, device)
    raster = rasterize_uv(mesh.v_uv, mesh.t_pos_idx, resolution)
    if len(raster.texel) == 0:
        raise ValueError("the UV layout covers no texel centre at this resolution")
    points = surface_points(mesh.v_pos, mesh.t_pos_idx, raster.face, raster.bary)
    channels = sum(MATERIAL_CHANNELS.values())
    values = torch.zeros(resolution * resolution, channels, device="cpu")  # maps are assembled on the CPU
    total = len(points)
    with torch.no_grad():
        for start in range(0, total, chunk):
            p = torch.from_numpy(points[start : start + chunk]).to(device)
            sample = field(p)
            check_material(sample, len(p))
            block = torch.cat([sample[k].float() for k in MATERIAL_KEYS], dim=1).cpu()
            values[torch.from_numpy(raster.texel[start : start + chunk])] = block
            if on_step is not None:
                on_step(min(start + chunk, total), total)
    mask = torch.from_numpy(raster.mask())
    filled = fill_gutters(values.view(resolution, resolution, channels), mask)
    maps, c = {}, 0
    for key in MATERIAL_KEYS:
        maps[key] = filled[..., c : c + MATERIAL_CHANNELS[key]]
        c += MATERIAL_CHANNELS[key]
    normal = F.normalize(maps["normal"], dim=-1, eps=1e-8)
    return TextureMaps(
        albedo=maps["albedo"].clamp(0, 1).numpy(),
        roughness=maps["roughness"].clamp(0, 1).numpy(),
        metallic=maps["metallic"].clamp(0, 1).numpy(),
        normal=normal.numpy(),
        coverage=mask.numpy(),
    )


def maps_from_mesh(mesh: Mesh, max_resolution: int = 4096, device: torch.device | str = "cpu") -> BakedMesh:
    """The mesh file's own textures as a :class:`BakedMesh` (to relight or re-export a result).

    The maps are resampled (bilinear) to one square size, the base colour's larger side (at most
    ``max_resolution``). Without a metallic-roughness texture, roughness is 0.5 and metallic 0;
    without a normal texture the surface is flat. The resampling runs on ``device``.

    Raises:
        ValueError: the mesh has no UVs or no base-colour texture (a point-colour or plain mesh).
    """
    if mesh.v_uv is None or mesh.texture is None:
        raise ValueError(
            f"{mesh.name!r} has no UV-mapped base-colour texture; load a textured GLB/glTF/OBJ "
            "(e.g. one written by flashtex.texture.gltf.write_glb), or texture it first"
        )
    res = min(max(mesh.texture.shape[:2]), max_resolution)

    def square(x: np.ndarray) -> np.ndarray:
        t = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)).to(device).permute(2, 0, 1)[None]
        if t.shape[-2:] != (res, res):
            t = F.interpolate(t, size=(res, res), mode="bilinear", align_corners=False, antialias=True)
        return t[0].permute(1, 2, 0).cpu().numpy()

    albedo = square(mesh.texture).clip(0.0, 1.0)
    if mesh.roughness_metallic is not None:
        rm = square(mesh.roughness_metallic).clip(0.0, 1.0)
    else:
        rm = np.concatenate([np.full((res, res, 1), 0.5), np.zeros((res, res, 1))], -1).astype(np.float32)
    if mesh.normal_map is not None:
        normal = square(mesh.normal_map)
        normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-6)
    else:
        normal = np.broadcast_to(np.array([0.0, 0.0, 1.0], np.float32), (res, res, 3)).copy()
    coverage = np.ones((res, res), bool)
    return BakedMesh(mesh, TextureMaps(albedo, rm[..., :1], rm[..., 1:], normal, coverage))


def surface_points(
    v_pos: np.ndarray, t_pos_idx: np.ndarray, face: np.ndarray, bary: np.ndarray
) -> np.ndarray:
    """Interpolate positions: (N,) faces and (N, 3) barycentrics -> (N, 3) float32 points."""
    check_shape("bary", bary, (face.shape[0], 3))
    corners = v_pos[t_pos_idx[face]]  # (N, 3 corners, 3 xyz)
    return np.einsum("nk,nkc->nc", bary, corners).astype(np.float32)


def fill_gutters(values: torch.Tensor, mask: torch.Tensor, dilate_rings: int = 4) -> torch.Tensor:
    """Fill the texels outside ``mask`` from the covered ones.

    The first ``dilate_rings`` rings around each island take the mean of their covered
    8-neighbours (sharp, exact at island borders); the rest comes from a push-pull pyramid,
    which reaches every texel and varies smoothly, so no mip level sees an empty colour.

    Args:
        values: (H, W, C) float texture; texels outside the mask are ignored.
        mask: (H, W) bool, True where ``values`` holds data; at least one True.
        dilate_rings: rings of exact dilation before push-pull, >= 0.

    Returns:
        (H, W, C) float32, equal to ``values`` inside the mask.
    """
    check_shape("values", values, ("H", "W", "C"))
    check_shape("mask", mask, values.shape[:2])
    if not bool(mask.any()):
        raise ValueError("mask must cover at least one texel")
    v, m = _dilate(values.permute(2, 0, 1).float(), mask.bool(), dilate_rings)
    out = _push_pull((v * m)[None], m[None, None].float())
    return out[0].permute(1, 2, 0).contiguous()


def _dilate(v: torch.Tensor, m: torch.Tensor, rings: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Grow (C, H, W) values by ``rings`` rings of 8-neighbour means; only ring texels are touched."""
    C, H, W = v.shape
    Wp = W + 2
    # One texel of padding that is never covered nor filled keeps neighbour offsets in bounds.
    vp = F.pad(v * m, (1, 1, 1, 1)).reshape(C, -1)
    mp = F.pad(m, (1, 1, 1, 1)).reshape(-1).clone()
    inner = F.pad(torch.ones(H, W, dtype=torch.bool, device=v.device), (1, 1, 1, 1)).reshape(-1)
    offsets = torch.tensor(
        [dy * Wp + dx for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx], device=v.device
    )
    near = F.max_pool2d(m[None, None].float(), 3, stride=1, padding=1)[0, 0] > 0
    ring = torch.nonzero(F.pad(near & ~m, (1, 1, 1, 1)).reshape(-1)).squeeze(1)
    for _ in range(rings):
        if len(ring) == 0:
            break
        nb = ring[:, None] + offsets  # (N, 8) flat neighbour indices
        w = mp[nb].float()
        count = w.sum(dim=1)
        vp[:, ring] = (vp[:, nb] * w).sum(dim=2) / count.clamp(min=1)
        mp[ring] = True
        nxt = (ring[:, None] + offsets).reshape(-1).unique()
        ring = nxt[~mp[nxt] & inner[nxt]]
    v_out = vp.reshape(C, H + 2, Wp)[:, 1:-1, 1:-1]
    m_out = mp.reshape(H + 2, Wp)[1:-1, 1:-1]
    return v_out.contiguous(), m_out.contiguous()


def _push_pull(v: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """v (1, C, H, W) premultiplied by m (1, 1, H, W) in {0, 1}; returns v with holes filled."""
    if min(v.shape[-2:]) <= 1 or bool(m.all()):
        return torch.where(m > 0, v / m.clamp(min=1e-12), v.sum((2, 3), True) / m.sum().clamp(min=1e-12))
    # Push: weighted 2x2 averages (ceil so odd sizes keep their border texels).
    vs = F.avg_pool2d(v, 2, ceil_mode=True) * 4
    ms = F.avg_pool2d(m, 2, ceil_mode=True) * 4
    coarse = _push_pull(vs / ms.clamp(min=1e-12) * (ms > 0), (ms > 0).float())
    up = F.interpolate(coarse, scale_factor=2, mode="nearest")[..., : v.shape[-2], : v.shape[-1]]
    # Pull: keep data where present, take the coarse estimate in holes.
    return torch.where(m > 0, v / m.clamp(min=1e-12), up)
