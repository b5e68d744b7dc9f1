"""One material a part, fitted to the reference views: the start and the anchor of a reconstruction.

Why (docs/benchmarks.md, "Metals"): no forward model here renders a metal exactly as a path
tracer does (the light other parts send back is missing), and a field free to vary its material
anywhere explains that error away with a partly diffuse, painted material. On the Blender
benchmark's metal asset the fit's loss ends 3.6x below the loss of the true material, with copper,
gold and aluminium at metallic 0.2-0.8. Held to one material a part, the same loss picks metal
(metallic error 0.16 on metal, 0.02 on dielectrics): a part's pixels together show whether its
colour is in its reflections or in its diffuse light, which one pixel cannot.

So when ``OptimizeConfig.lambda_parts`` is above 0, a reconstruction first fits one constant
material to each part of the mesh (:func:`~flashtex.mesh.parts.face_parts`, the pieces that share
no surface) at the reference views (:func:`fit_part_materials`), starts the field there
(:func:`start_field`), and then holds each point's metallic and roughness near its part's
(:class:`PartAnchorTerm`) while the albedo takes the detail.

Materials follow :mod:`flashtex.texture.field`; a table is (K, 5) float32: linear albedo (3),
roughness, metallic, one row a part, each within the field's ranges
(:func:`flashtex.texture.ranges.ranges_of`).
"""

from __future__ import annotations

import logging
import time

import torch

from ..core.color import linear_to_display
from ..core.stage_times import STAGE_MESSAGES
from ..mesh.surface_points import SurfaceSampler
from ..render.gbuffer import RenderMesh, surface
from ..render.shading import shade
from ..texture.hashgrid import remap
from ..texture.ranges import FieldRanges
from .context import StepContext, requested

_log = logging.getLogger("flashtex")

PART_STEPS = 400  # Adam steps of the part fit (lr PART_LR)
PART_LR = 0.05
PART_PIXELS = 65536  # reference pixels the part fit shades, a fixed random subset
START_STEPS = 200  # Adam steps that start the field at the part materials
# The part fit's loss has two basins, paint and a lighter rough metal, and which one a fit from a
# single start ends in depends on the views: from a quarter metallic, anti-aliased references of
# red paint end in the metal one, at 1800x the paint's loss (tests/flashtex/test_part_materials.py).
# So each part is fitted from each of these metallic starts (shares of the range) at once, and
# keeps the first start's material unless a later one's loss is below START_GAIN times it: where
# the views cannot tell paint from a rough metal, the part stays paint.
START_METALLIC = (0.05, 0.9)
START_GAIN = 0.99
MIN_PART_PIXELS = 64  # a part seen by fewer reference pixels keeps no material of its own


def table_materials(logits: torch.Tensor, ranges: FieldRanges) -> torch.Tensor:
    """(K, 5) materials (albedo 3, roughness, metallic) of (K, 5) logits, each squeezed into
    ``ranges`` by a sigmoid."""
    s = torch.sigmoid(logits)
    albedo, roughness = remap(s[:, :3], ranges.albedo), remap(s[:, 3:4], ranges.roughness)
    return torch.cat([albedo, roughness, remap(s[:, 4:5], ranges.metallic)], 1)


def fit_part_materials(
    recon, ctx: StepContext, face_part: torch.Tensor, ranges: FieldRanges
) -> tuple[torch.Tensor, torch.Tensor]:
    """One constant material a part that best renders the reference views.

    Args:
        recon: the run's :class:`~flashtex.stage2.reconstruction.ReconstructionTerm` (its
            references, cameras, light, masks and shadows, which it keeps for the run).
        ctx: a step context of the run (its mesh, config and generator).
        face_part: (F,) int64 the part of each face of ``ctx.mesh``, in [0, K).
        ranges: the field's ranges.

    Returns:
        ``(table, seen)``: (K, 5) float32 materials, and (K,) bool, the parts the views show
        enough of (:data:`MIN_PART_PIXELS`); an unseen part's row is the ranges' middle.
    """
    if recon.use_occlusion:
        recon.occlusion(ctx)  # the shadows are the reconstruction's, made once: timed on their own
    t0 = time.perf_counter()
    mesh, cfg = ctx.mesh, ctx.config
    res = cfg.resolution
    k = int(face_part.max()) + 1 if face_part.numel() else 1
    face_part = face_part.to(mesh.device)
    with torch.no_grad():
        surf = surface(mesh, recon.cameras.to(mesh.device), res, res, cfg.backend)
        label = torch.where(surf.mask, face_part[surf.vis.face.clamp(min=0)], -1)
        chosen = inner_pixels(label)
        counted = recon.counted(res, mesh.device)
        if counted is not None:
            chosen &= counted
        flat = chosen.reshape(-1).nonzero().squeeze(1)
        if flat.numel() > PART_PIXELS:
            keep = flat[torch.randperm(flat.numel(), generator=ctx.generator)[:PART_PIXELS].to(flat.device)]
            chosen = torch.zeros_like(chosen).reshape(-1).index_fill_(0, keep, True).reshape(chosen.shape)
        light = recon.light
        if recon.use_occlusion:
            light = recon.occlusion(ctx).light_for(surf.points, chosen)
        part = label[chosen]
        normal, view = surf.normals[chosen], surf.view_dirs[chosen]
        target = recon.target(res, mesh.device)[chosen]
        seen = torch.bincount(part, minlength=k) >= MIN_PART_PIXELS
        # Each part's share of the surface (the sampler's face weights are the faces' shares).
        shares = SurfaceSampler(mesh.v_pos, mesh.t_pos_idx).weights.to(mesh.device)
        area = torch.bincount(face_part, weights=shares, minlength=k)
    # The run's own weights: the metallic prior's pull relative to the views' (both per point).
    binary = cfg.lambda_metallic_binary / max(cfg.lambda_recon, 1e-12)
    # Every start is a block of k rows, fitted at once: start s of part j is row s * k + j.
    starts = len(START_METALLIC)
    logits = torch.zeros(starts, k, 5, device=mesh.device)
    logits[..., 4] = torch.logit(logits.new_tensor(START_METALLIC))[:, None]
    logits = logits.reshape(starts * k, 5).requires_grad_(True)
    area = area.repeat(starts)
    opt = torch.optim.Adam([logits], lr=PART_LR)
    for _ in range(PART_STEPS):
        loss = _part_losses(logits, ranges, part, normal, view, target, light, area, binary, k).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():
        losses = _part_losses(logits, ranges, part, normal, view, target, light, area, binary, k)
        losses = losses.reshape(starts, k)
        table = table_materials(logits, ranges).reshape(starts, k, 5)
        every = torch.arange(k, device=mesh.device)
        best = torch.zeros(k, dtype=torch.long, device=mesh.device)
        for s in range(1, starts):
            best = torch.where(losses[s] < START_GAIN * losses[best, every], s, best)
        table = table[best, every]
        table[~seen] = table_materials(torch.zeros(1, 5, device=mesh.device), ranges)
    metal_starts = int((best[seen] > 0).sum())
    _log.info(STAGE_MESSAGES["part fit"], k, int(seen.sum()), metal_starts, time.perf_counter() - t0)
    return table, seen


def _part_losses(logits: torch.Tensor, ranges: FieldRanges, part: torch.Tensor, normal: torch.Tensor,
                 view: torch.Tensor, target: torch.Tensor, light, area: torch.Tensor,
                 binary: float, parts: int) -> torch.Tensor:  # fmt: skip
    """(S * K,) each row's share of the part fit's loss: the squared display error of its part's
    pixels over all P pixels (times 3 channels), plus the metallic prior on its surface share.

    ``logits`` (S * K, 5), S starts of K parts; ``part`` (P,) int64 each pixel's part;
    ``normal``, ``view`` (P, 3) world space; ``target`` (P, 3) display RGB in [0, 1]; ``light``
    the run's light for those pixels; ``area`` (S * K,) each row's part's surface share;
    ``binary`` the prior's weight relative to the views'; ``parts`` K.
    """
    table = table_materials(logits, ranges)
    losses = []
    for block in table.split(parts):
        m = block.index_select(0, part)  # backward: an index_add, ~25x cheaper than block[part]'s
        rgb = shade(normal, view, m[:, :3], m[:, 4:5], m[:, 3:4], light)
        error = ((linear_to_display(rgb) - target) ** 2).sum(1) / (3 * max(len(part), 1))
        losses.append(torch.zeros(parts, dtype=error.dtype, device=error.device).index_add_(0, part, error))
    u = (table[:, 4] - ranges.metallic[0]) / (ranges.metallic[1] - ranges.metallic[0])
    return torch.cat(losses) + binary * area * u * (1 - u)


def inner_pixels(label: torch.Tensor) -> torch.Tensor:
    """(N, H, W) bool: the pixels of a part whose 4 neighbours show the same part.

    ``label`` (N, H, W) int64, each pixel's part, -1 for the background. A pixel on a silhouette
    or a part's border mixes two surfaces in a path tracer's or a camera's image (anti-aliasing),
    so the part fit leaves it out.
    """
    same = label >= 0
    padded = torch.nn.functional.pad(label[:, None].float(), (1, 1, 1, 1), value=-1.0)[:, 0].long()
    h, w = label.shape[1:]
    for dy, dx in ((0, 1), (2, 1), (1, 0), (1, 2)):
        same &= padded[:, dy : dy + h, dx : dx + w] == label
    return same


def start_field(field: torch.nn.Module, mesh: RenderMesh, face_part: torch.Tensor, table: torch.Tensor,
                generator: torch.Generator, steps: int = START_STEPS) -> None:  # fmt: skip
    """Train ``field`` in place (Adam, lr 0.01) to output its part's material of ``table``
    (K, 5) at random surface points of ``mesh``: the start of the reconstruction."""
    sampler = SurfaceSampler(mesh.v_pos, mesh.t_pos_idx)
    face_part = face_part.to(mesh.device)
    opt = torch.optim.Adam(field.parameters(), lr=0.01)
    for _ in range(steps):
        face, bary = sampler.sample(8192, generator)
        want = table[face_part[face]]
        got = field(sampler.points(face, bary))
        loss = ((got["albedo"] - want[:, :3]) ** 2).mean() + ((got["roughness"] - want[:, 3:4]) ** 2).mean()
        loss = loss + ((got["metallic"] - want[:, 4:5]) ** 2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()


class PartAnchorTerm:
    """``weight * mean((m - m_k)^2 + (r - r_k)^2)``: each point's metallic ``m`` and roughness
    ``r`` held near its part's ``(m_k, r_k)`` of the table, at random surface points (kind
    ``"reg"``; parts the views do not show are free).

    Args:
        mesh: the run's mesh; face_part: (F,) int64 its faces' parts.
        table: (K, 5) materials; seen: (K,) bool, the parts to hold.
        weight: the term's weight (``OptimizeConfig.lambda_parts``).
        points: random surface points a step.
    """

    name = "parts"
    kind = "reg"

    def __init__(self, mesh: RenderMesh, face_part: torch.Tensor, table: torch.Tensor, seen: torch.Tensor,
                 weight: float, points: int = 8192) -> None:  # fmt: skip
        self.sampler = SurfaceSampler(mesh.v_pos, mesh.t_pos_idx)
        self.face_part, self.table, self.seen = face_part.to(mesh.device), table.detach(), seen
        self.weight, self.points = float(weight), int(points)

    def request(self, ctx: StepContext) -> torch.Tensor:
        """This step's points, evaluated in the step's shared field call."""
        face, bary = self.sampler.sample(self.points, ctx.generator)
        self._part = self.face_part[face]
        return self.sampler.points(face, bary)

    def __call__(self, ctx: StepContext) -> torch.Tensor | None:
        out, part = requested(ctx, self.name), self._part
        want = self.table[part]
        held = self.seen[part][:, None].to(want.dtype)
        err = (out["metallic"] - want[:, 4:5]) ** 2 + (out["roughness"] - want[:, 3:4]) ** 2
        return self.weight * (err * held).mean()
