"""The surface no reference view sees, and a loss that fills it from the nearest surface one sees.

Four fixed views leave parts of most meshes unseen: the insides of linked rings, the underside of
a base, the faces two parts hide from each other. Reconstruction trains the field only where a
view sees the surface; elsewhere the field keeps what its hash grid holds (its start, or what
hash collisions with seen parts put there), and renders wrong from any other view. In the
method, score distillation paints those parts; a run from reference views alone has nothing that
does. The fill is the usual inpainting prior: an unseen point looks like the nearest point a view
sees.

* :func:`pixels_showing`: how well N views show a point, by projecting it into each view and
  counting the pixels round it whose surface is the point itself, within a tolerance of a few
  pixels' footprint: 0 when hidden, 9 in the open.
* :func:`nearest_points`: the nearest of a set of points, chunked to bound memory.
* :func:`unseen_pairs`: a pool of random surface points, split into seen and unseen, each unseen
  one paired with its nearest clearly seen one (Euclidean, through the air: the inner face of a
  ring is paired with the nearest face seen, which may be the ring it links).
* :class:`UnseenFillTerm`: ``weight * mean |f(p) - sg(f(q))|^2`` over albedo, roughness and
  metallic, for unseen points ``p`` and their partners ``q`` (``sg``: no gradient to ``q``, so
  the seen surface is not pulled towards the unseen one). The tangent-space normal is left to
  :class:`flashtex.stage2.priors.BumpTerm`: a perturbation copied across tangent frames means
  nothing.

Conventions: world space as :mod:`flashtex.render.cameras`; points (P, 3) float32 on the mesh's device.
Pools and batches are drawn from the run's CPU generator (:mod:`flashtex.core.draws`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace

import torch

from ..core import draws
from ..core.checks import check_range, check_shape
from ..mesh.surface_points import SurfaceSampler
from ..render.cameras import Cameras
from ..render.gbuffer import RenderMesh, Surface, surface
from .context import requested

_log = logging.getLogger("flashtex")

FILL_KEYS = ("albedo", "roughness", "metallic")
DEFAULT_POOL = 65536
DEFAULT_BATCH = 8192
DEFAULT_TOLERANCE_PX = 3.0


def pixels_showing(
    points: torch.Tensor, cameras: Cameras, surf: Surface, tolerance_px: float = DEFAULT_TOLERANCE_PX
) -> torch.Tensor:
    """(P,) int64 in [0, 9]: in the view that shows each point best, how many of the 3 x 3
    pixels round its projection show it.

    A pixel shows ``p`` when ``p`` projects in front of the view, the pixel lies in the image and
    its surface point is within ``tolerance_px`` pixel footprints of ``p`` (a footprint is
    ``depth / focal_px``: the width one pixel covers at the point's depth). A point hidden behind
    other surface projects onto that surface, far from itself: 0. A point in the open: 9. In
    between lie points within a pixel of a silhouette (their own, or one in front of them) and
    surfaces seen edge-on, where a view's pixels mix what they show. A surface less than
    ``tolerance_px`` footprints behind another counts as shown by it.

    Args:
        points: (P, 3) world points on the mesh.
        cameras: the N views, on the points' device.
        surf: their :class:`~flashtex.render.gbuffer.Surface`, (N, H, W, ...), at any size.
        tolerance_px: the match distance, in footprints, > 0.

    Example:
        >>> from flashtex.render.cameras import orbit_cameras
        >>> quads = RenderMesh(torch.tensor([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0],
        ...                                  [-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1]]) * 0.5,
        ...                    torch.tensor([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]]),
        ...                    torch.tensor([[0.0, 0, 1]] * 8))
        >>> cams = orbit_cameras([0.0], [0.0], 3.0, 60.0)  # on +Z, looking at the origin
        >>> # On the front quad, behind it on the back one, on the front quad's edge:
        >>> pixels_showing(torch.tensor([[0.2, 0.1, 0.0], [0.2, 0.1, -0.5], [0.5, 0.0, 0.0]]), cams,
        ...                surface(quads, cams, 64, 64))
        tensor([9, 0, 3])
    """
    check_shape("points", points, ("P", 3))
    check_range("tolerance_px", tolerance_px, 1e-3, 1e3)
    n, h, w = surf.mask.shape
    xy, depth = cameras.project(points, h, w)  # (N, P, 2), (N, P)
    col, row = xy[..., 0].floor().long(), xy[..., 1].floor().long()
    footprint = depth.clamp(min=1e-6) / cameras.focal_px(h)[:, None]
    mask, surface_points = surf.mask.reshape(n, -1), surf.points.reshape(n, -1, 3)
    count = torch.zeros_like(depth, dtype=torch.long)  # (N, P)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            r, c = row + dr, col + dc
            inside = (depth > 0) & (c >= 0) & (c < w) & (r >= 0) & (r < h)
            flat = r.clamp(0, h - 1) * w + c.clamp(0, w - 1)  # (N, P)
            covered = torch.gather(mask, 1, flat)
            there = torch.gather(surface_points, 1, flat[..., None].expand(-1, -1, 3))
            close = (there - points[None]).norm(dim=-1) <= tolerance_px * footprint
            count += inside & covered & close
    return count.max(0).values


def nearest_points(queries: torch.Tensor, candidates: torch.Tensor, chunk: int = 512) -> torch.Tensor:
    """(Q,) int64 index into ``candidates`` (C, 3) of the one nearest each of ``queries`` (Q, 3),
    by Euclidean distance; at most ``chunk`` x C distances are held at once.

    Example:
        >>> nearest_points(torch.tensor([[0.9, 0.0, 0.0], [0.0, 0.0, 0.2]]), torch.eye(3))
        tensor([0, 2])
    """
    check_shape("queries", queries, ("Q", 3))
    check_shape("candidates", candidates, ("C", 3))
    if candidates.shape[0] == 0:
        raise ValueError("nearest_points needs at least one candidate. Got 0")
    out = [torch.cdist(q, candidates).argmin(1) for q in queries.split(chunk)]
    return torch.cat(out) if out else queries.new_zeros(0, dtype=torch.long)


@dataclass(frozen=True)
class UnseenPairs:
    """Unseen surface points and the nearest clearly seen point of each (both (U, 3), on the
    mesh's device), and the fraction of the pool the views see (the fraction of surface area,
    within sampling noise)."""

    unseen: torch.Tensor
    partner: torch.Tensor
    seen_fraction: float

    def __len__(self) -> int:
        return self.unseen.shape[0]


def unseen_pairs(
    mesh: RenderMesh,
    cameras: Cameras,
    size: int,
    generator: torch.Generator,
    pool: int = DEFAULT_POOL,
    backend: str = "auto",
    tolerance_px: float = DEFAULT_TOLERANCE_PX,
    masks: torch.Tensor | None = None,
) -> UnseenPairs:
    """Draw ``pool`` points uniformly over the surface, tell which the N views (rendered at
    ``size`` x ``size``) see, and pair each unseen one with its nearest clearly seen one.

    Unseen: no pixel of any view shows the point (:func:`pixels_showing` 0). Clearly seen: all 9
    pixels round it in some view do. The points between are neither filled nor copied from: a
    surface just behind a silhouette is seen, but its pixels are fitted to a mix of it and what
    stands in front (the render's jitter moves the silhouette across them), so its colour is not
    the surface's. With nothing clearly seen there is nothing to copy from: no pairs. Runs on the
    mesh's device; ``generator`` is a CPU generator. ``masks`` (N, H, W) float in [0, 1], at any
    size: the pixels of each view that show the object (the rest, thresholded at 0.5, show no
    surface), or None.
    """
    check_range("pool", pool, 1, 1 << 22)
    cams = cameras.to(mesh.device)
    sampler = SurfaceSampler(mesh.v_pos, mesh.t_pos_idx)
    with torch.no_grad():
        points = sampler.points(*sampler.sample(pool, generator))
        surf = surface(mesh, cams, size, size, backend)
        if masks is not None:
            m = masks.to(mesh.device, torch.float32)[:, None]
            m = torch.nn.functional.interpolate(m, size=(size, size), mode="bilinear", antialias=True)
            surf = replace(surf, mask=surf.mask & (m[:, 0] > 0.5))
        showing = pixels_showing(points, cams, surf, tolerance_px)
        unseen, clear = points[showing == 0], points[showing == 9]
        fraction = float((showing > 0).float().mean())
        if clear.shape[0] == 0:
            return UnseenPairs(unseen[:0], unseen[:0], fraction)
        partner = clear[nearest_points(unseen, clear)]
    return UnseenPairs(unseen, partner, fraction)


class UnseenFillTerm:
    """``weight * mean_p sum_k |f_k(p) - sg(f_k(q(p)))|^2`` over k in albedo, roughness,
    metallic, for ``batch`` unseen points ``p`` a step (drawn from the pairs) and their nearest
    seen points ``q(p)``; a :class:`flashtex.stage2.context.LossTerm` of kind ``"fill"``.

    The pairs are made on first use (:func:`unseen_pairs`, for the run's mesh, at its resolution
    and on its device, from its generator). The step's points are asked for before the step
    (:meth:`request`), so they ride on its shared field call
    (:func:`flashtex.stage2.context.surface_neighbours`). None (the step skips it) when ``weight`` is 0
    or the views see the whole surface.

    Args:
        cameras: the N reference cameras (as the references were made, unjittered).
        weight: the loss weight, >= 0.
        pool, batch: points drawn once, and unseen points used per step.
        masks: (N, H, W) float in [0, 1], the pixels of each view that show the object, or None.
    """

    name = "fill"
    kind = "fill"

    def __init__(
        self,
        cameras: Cameras,
        weight: float,
        pool: int = DEFAULT_POOL,
        batch: int = DEFAULT_BATCH,
        masks: torch.Tensor | None = None,
    ) -> None:
        if not weight >= 0:
            raise ValueError(f"the fill weight must be >= 0. Got {weight}")
        check_range("batch", batch, 1, 1 << 20)
        self.cameras, self.weight, self.pool, self.batch = cameras.to("cpu"), float(weight), pool, batch
        self.masks = masks
        self._pairs: dict[tuple, UnseenPairs] = {}

    def pairs(self, ctx) -> UnseenPairs:
        """The pairs for this run's mesh, resolution and device (made once)."""
        cfg = ctx.config
        key = (cfg.resolution, ctx.mesh.device)
        if key not in self._pairs:
            t0 = time.perf_counter()
            pairs = unseen_pairs(
                ctx.mesh, self.cameras, cfg.resolution, ctx.generator, self.pool, cfg.backend,
                masks=self.masks,
            )  # fmt: skip
            _log.info(
                "%.1f%% of the surface is unseen by the %d reference views; filled from the nearest "
                "seen surface (pairs made in %.1f s)",
                100.0 * (1.0 - pairs.seen_fraction),
                len(self.cameras),
                time.perf_counter() - t0,
            )
            self._pairs[key] = pairs
        return self._pairs[key]

    def request(self, ctx) -> torch.Tensor | None:
        """(2 batch, 3) this step's unseen points, then their partners, drawn from the run's
        generator; None (the step skips the term) when ``weight`` is 0 or nothing is unseen."""
        if self.weight <= 0:
            return None
        pairs = self.pairs(ctx)
        if len(pairs) == 0:
            return None
        pick = (draws.rand((self.batch,), ctx.generator) * len(pairs)).long().clamp(max=len(pairs) - 1)
        pick = pick.to(pairs.unseen.device)
        return torch.cat([pairs.unseen[pick], pairs.partner[pick]])

    def __call__(self, ctx) -> torch.Tensor | None:
        if self.name not in ctx.cache.requests:
            points = self.request(ctx)  # called on its own, outside optimize_field
            if points is None:
                return None
            ctx.cache.requests[self.name] = points
        out = requested(ctx, self.name)
        loss = 0.0
        for key in FILL_KEYS:
            at_p, at_q = out[key].chunk(2)
            loss = loss + ((at_p - at_q.detach()) ** 2).sum(-1).mean()
        return self.weight * loss
