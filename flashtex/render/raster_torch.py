"""The plain-torch rasteriser (CPU or CUDA): the reference every other backend is checked against.

Edge functions are evaluated so that two triangles sharing an edge get exactly opposite values,
and a pixel centre exactly on an edge belongs to one side only, so closed meshes have no cracks
and no doubly covered pixels (:mod:`flashtex.render.raster` states the conventions).
"""

from __future__ import annotations

import torch

from .cameras import Cameras
from .visibility import _KEY_EMPTY, NEAR_DEPTH, Visibility, _empty_visibility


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
