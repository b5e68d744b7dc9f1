"""Stage 2 of FlashTex: optimise a texture field against reference views (plus pluggable terms).

The loop (Adam, lr 0.01) renders the field on the mesh, evaluates each active :class:`LossTerm`
and steps the optimiser. The reconstruction term compares renders at the (jittered) canonical
cameras under the reference light with the reference views, on the pixels the mesh covers only;
the regulariser keeps albedo smooth under a small random 3D offset. The SDS term of the
diffusion guidance plugs in as one more term; :class:`Schedule` is the one place that decides
which terms run at a step (design.md: 50 warm-up steps of reconstruction, then SDS and
reconstruction alternate).

Images: references are ComfyUI IMAGE tensors, (N, H, W, 3) float32 display sRGB in [0, 1];
renders are linear and converted to display sRGB (clamped) before comparison.

Device: the loop runs where the :class:`~flashtex.render.RenderMesh` is; the field is copied
there, references and cameras are moved there, and the light must be there (``light.to``). Small
random draws come from one CPU generator (:mod:`flashtex.draws`), and losses stay on the device
until the run ends, so a step reads nothing back but the rasteriser's chunk sizes.
"""

from __future__ import annotations

import copy
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import torch
import torch.nn.functional as F

from . import draws
from .cameras import Cameras, orbit_tensors, turned_by_pixels
from .checks import check_shape
from .color import linear_to_display, srgb_to_linear_torch
from .devices import concrete
from .occlusion import ViewOcclusion
from .render import RenderMesh, Surface, surface
from .sampling import SurfaceSampler
from .shading import perturb_normal, shade

_log = logging.getLogger("flashtex")


@dataclass(frozen=True)
class OptimizeConfig:
    """Settings of the loop; defaults are the paper's / the official code's (design.md)."""

    iterations: int = 400
    lr: float = 0.01
    resolution: int = 512
    # Orbit jitter absorbs the misalignment of generated views; pixel jitter (a shift within the
    # pixel, in pixels) fits each pixel's whole area, as cameras and renderers record it. Without
    # either, the field is only ever seen at the same pixel centres and is free between them.
    jitter_deg: float = 1.0
    pixel_jitter: float = 1.0
    lambda_recon: float = 1000.0
    ssim_weight: float = 0.2
    lambda_reg: float = 10.0
    # Material priors (flashtex.material_priors): what one light cannot decide. Weights chosen
    # by the Blender benchmark (README "Fidelity against Blender"): they took a dielectric's
    # recovered metallic from 0.25 to 0.03 and raised held-out PSNR on every asset.
    lambda_metallic_binary: float = 10.0
    lambda_roughness_smooth: float = 100.0
    lambda_bump: float = 10.0
    # Fill of the surface no reference view sees, from the nearest seen surface
    # (flashtex.unseen): without it, a reference-only run leaves those parts as its hash grid has
    # them. With SDS it runs in the warm-up only: then SDS paints them.
    lambda_fill: float = 10.0
    # Shadows in the reconstruction's forward model (flashtex.occlusion): for references from a
    # path tracer or photos, whose shadows would otherwise be painted into the albedo. Off by
    # default: LightControlNet's images follow its conditioning, which has none.
    occlusion: bool = False
    reg_offset: float = 0.01
    reg_points: int = 16384
    seed: int = 0
    backend: str = "auto"

    def validate(self) -> None:
        if self.iterations < 1:
            raise ValueError(f"iterations must be >= 1. Got {self.iterations}")
        if not 16 <= self.resolution <= 2048:
            raise ValueError(f"resolution must be in [16, 2048]. Got {self.resolution}")
        if self.lr <= 0:
            raise ValueError(f"lr must be > 0. Got {self.lr}")
        if not self.lambda_fill >= 0:
            raise ValueError(f"lambda_fill must be >= 0. Got {self.lambda_fill}")
        if not 0 <= self.pixel_jitter <= 4:
            raise ValueError(f"pixel_jitter must be in [0, 4] pixels. Got {self.pixel_jitter}")


@dataclass
class StepContext:
    """What a loss term sees at one step."""

    step: int
    field: torch.nn.Module
    mesh: RenderMesh
    config: OptimizeConfig
    generator: torch.Generator  # the run's CPU generator (flashtex.draws)
    schedule: Schedule | None = None
    cache: dict = field(default_factory=dict)  # values several terms share within the step


def surface_neighbours(ctx: StepContext, sampler: SurfaceSampler) -> tuple[dict, dict]:
    """The field at this step's random surface points ``p`` and their neighbours ``q = p + delta``.

    ``reg_points`` points drawn on the surface (``sampler``, from the run's generator), ``delta``
    ~ N(0, ``reg_offset``^2) per axis. Drawn and evaluated once a step, by the first term that
    asks, and shared by the regularisers: one field call (and its backward) instead of one a
    term, which on a hash grid costs about as much for 8k points as for 100k (its backward
    clears and adds a gradient the size of the whole table). The same call evaluates the points
    terms asked for before the step (:func:`requested`).

    Returns:
        ``(at_p, at_q)``: the field's outputs (:mod:`flashtex.field`), each (reg_points, C).
    """
    if "surface_neighbours" not in ctx.cache:
        cfg = ctx.config
        p = sampler.points(*sampler.sample(cfg.reg_points, ctx.generator))
        q = p + draws.normal(p.shape, ctx.generator, p.device) * cfg.reg_offset
        asked = ctx.cache.get("requests", {})
        parts = [p, q, *asked.values()]
        out = ctx.field(torch.cat(parts))
        split = {k: v.split([x.shape[0] for x in parts]) for k, v in out.items()}
        pieces = [{k: split[k][i] for k in split} for i in range(len(parts))]
        ctx.cache["surface_neighbours"] = (pieces[0], pieces[1])
        ctx.cache["answers"] = dict(zip(asked, pieces[2:], strict=True))
    return ctx.cache["surface_neighbours"]


def requested(ctx: StepContext, name: str) -> dict[str, torch.Tensor]:
    """The field at the points term ``name`` asked for this step (its ``request``), from the
    step's shared call when one was made (:func:`surface_neighbours`), else evaluated now."""
    answers = ctx.cache.setdefault("answers", {})
    if name not in answers:
        answers[name] = ctx.field(ctx.cache["requests"][name])
    return answers[name]


class LossTerm(Protocol):
    """One weighted loss; returns a scalar tensor (with gradient) or None to skip the step.

    A term may also have ``request(ctx) -> (P, 3) points or None``, called before the step's
    terms run: the field at those points comes with the step's shared field call, and the term
    reads it with :func:`requested`.
    """

    name: str

    def __call__(self, ctx: StepContext) -> torch.Tensor | None: ...


@dataclass(frozen=True)
class Schedule:
    """Which kinds of term run at a step, and how far the run is past its warm-up.

    ``"recon"`` terms always run before ``warmup``; with ``alternate``, ``"sds"`` terms run on
    even steps after warm-up and ``"recon"`` on odd ones; ``"reg"`` terms every step; ``"fill"``
    terms (what the references do not see) every step, but with ``alternate`` only in the
    warm-up: after it, SDS paints those parts, from the warm-up's fill as its start.
    """

    warmup: int = 50
    alternate: bool = False

    def __post_init__(self) -> None:
        if self.warmup < 0:
            raise ValueError(f"warmup must be >= 0. Got {self.warmup}")

    def active(self, kind: str, step: int) -> bool:
        if kind == "reg":
            return True
        if kind == "fill":
            return not self.alternate or step < self.warmup
        if not self.alternate or step < self.warmup:
            return kind == "recon"
        return (kind == "sds") == ((step - self.warmup) % 2 == 0)

    def progress(self, step: int, iterations: int) -> float:
        """Fraction of the steps after warm-up done at ``step``: 0 at the end of the warm-up (or
        the last step, if the warm-up is longer than the run), 1 at the last step."""
        start = min(self.warmup, iterations - 1)
        span = max(iterations - 1 - start, 1)
        return (step - start) / span


def render_field(
    field: Callable, surf: Surface, light, use_bump: bool = True
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Shade the field at the visible pixels of ``surf``.

    Returns:
        (M, 3) linear radiance of the M covered pixels (in ``surf.mask`` order) and the field's
        material outputs for them.
    """
    pts = surf.points[surf.mask]
    material = field(pts)
    n = surf.normals[surf.mask]
    if use_bump and surf.tangents is not None:
        n = perturb_normal(n, surf.tangents[surf.mask], material["normal"])
    rgb = shade(
        n, surf.view_dirs[surf.mask], material["albedo"], material["metallic"], material["roughness"], light
    )
    return rgb, material


def jittered(
    cameras: Cameras,
    jitter_deg: float,
    generator: torch.Generator,
    pixel_jitter: float = 0.0,
    height: int = 512,
) -> Cameras:
    """The same cameras with azimuth and elevation moved by N(0, jitter_deg) each, then turned so
    that the image moves by U(-pixel_jitter / 2, pixel_jitter / 2) pixels of an image ``height``
    tall along x and y; drawn from the CPU ``generator``, made on the CPU (a few numbers: the
    renderer moves them)."""
    cameras = cameras.to("cpu")
    if jitter_deg > 0:
        noise = draws.normal((len(cameras), 2), generator) * jitter_deg
        dist = cameras.eye.norm(dim=-1)
        cameras = orbit_tensors(
            cameras.azimuth_deg + noise[:, 0], cameras.elevation_deg + noise[:, 1], dist, cameras.fov_deg
        )
    if pixel_jitter > 0:
        shift = (draws.rand((len(cameras), 2), generator) - 0.5) * pixel_jitter
        cameras = turned_by_pixels(cameras, shift, height)
    return cameras


def masked_ssim_loss(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor, window: int = 11) -> torch.Tensor:
    """1 - SSIM of (N, H, W, 3) images over the pixels in ``mask`` (N, H, W); background zeroed."""
    import kornia

    m = mask[..., None].float()
    ssim_map = kornia.metrics.ssim((a * m).permute(0, 3, 1, 2), (b * m).permute(0, 3, 1, 2), window)
    weight = mask[:, None].float().expand_as(ssim_map)
    return 1.0 - (ssim_map * weight).sum() / weight.sum().clamp(min=1.0)


class ReconstructionTerm:
    """lambda_recon * (L2 + ssim_weight * (1 - SSIM)) between renders and reference views.

    Args:
        references: (N, H, W, 3) display-sRGB reference views in [0, 1], one per camera, on any
            device; resized to the render resolution and moved to the mesh's device on first use.
        cameras: the N cameras the references were made from.
        light: the light they were made under, on the mesh's device.

    With ``config.occlusion`` the renders are shadowed by the mesh itself (:meth:`occlusion`),
    as a path tracer's or a camera's references are.
    """

    name = "recon"

    def __init__(self, references: torch.Tensor, cameras: Cameras, light) -> None:
        check_shape("references", references, ("N", "H", "W", 3))
        if references.shape[0] != len(cameras):
            raise ValueError(
                f"got {references.shape[0]} reference views for {len(cameras)} cameras; they must match "
                "(split a 2x2 sheet into 4 views with flashtex.grid.split_grid)"
            )
        self.references = references.float().clamp(0, 1)
        self.cameras = cameras.to("cpu")
        self.light = light
        self._resized: dict[tuple[int, torch.device], torch.Tensor] = {}
        self._occlusion: dict[tuple[int, torch.device], ViewOcclusion] = {}
        self.last_render: torch.Tensor | None = None

    def target(self, res: int, device: torch.device | str = "cpu") -> torch.Tensor:
        """(N, res, res, 3) the references at the render size, on ``device`` (cached)."""
        key = (res, concrete(device))
        if key not in self._resized:
            ref = self.references.to(device).permute(0, 3, 1, 2)
            if ref.shape[-1] != res or ref.shape[-2] != res:
                ref = F.interpolate(
                    ref, size=(res, res), mode="bilinear", antialias=True, align_corners=False
                )
            self._resized[key] = ref.permute(0, 2, 3, 1).contiguous()
        return self._resized[key]

    def occlusion(self, ctx: StepContext) -> ViewOcclusion:
        """The shadowing ratios at the (unjittered) reference views, made on first use. What the
        blocked directions see instead of the sky is the references' mean linear radiance."""
        cfg = ctx.config
        key = (cfg.resolution, ctx.mesh.device)
        if key not in self._occlusion:
            t0 = time.perf_counter()
            target = self.target(cfg.resolution, ctx.mesh.device)
            cams = self.cameras.to(ctx.mesh.device)
            with torch.no_grad():
                surf = surface(ctx.mesh, cams, cfg.resolution, cfg.resolution, cfg.backend)
                indirect = srgb_to_linear_torch(target[surf.mask]).mean(0)
            self._occlusion[key] = ViewOcclusion(
                ctx.mesh, cams, cfg.resolution, self.light, indirect, backend=cfg.backend, surf=surf
            )
            _log.info("shadows at %d reference views measured in %.1f s", len(cams), time.perf_counter() - t0)
        return self._occlusion[key]

    def __call__(self, ctx: StepContext) -> torch.Tensor:
        cfg = ctx.config
        cams = jittered(self.cameras, cfg.jitter_deg, ctx.generator, cfg.pixel_jitter, cfg.resolution)
        with torch.no_grad():
            surf = surface(ctx.mesh, cams, cfg.resolution, cfg.resolution, cfg.backend)
        light = self.light
        if cfg.occlusion:
            light = self.occlusion(ctx).light_for(surf.points, surf.mask)
        rgb, _ = render_field(ctx.field, surf, light)
        image = rgb.new_zeros(*surf.mask.shape, 3)
        image = image.masked_scatter(surf.mask[..., None].expand_as(image), linear_to_display(rgb))
        target = self.target(cfg.resolution, image.device)
        l2 = ((image - target) ** 2)[surf.mask].mean()
        loss = l2
        if cfg.ssim_weight > 0:
            loss = loss + cfg.ssim_weight * masked_ssim_loss(image, target, surf.mask)
        self.last_render = image.detach()
        return cfg.lambda_recon * loss


class AlbedoSmoothnessTerm:
    """lambda_reg * mean |albedo(p) - albedo(p + delta)|^2 at random surface points, delta ~
    N(0, reg_offset^2) per axis (the official code's smoothness regulariser)."""

    name = "reg"

    def __init__(self, mesh: RenderMesh) -> None:
        self.sampler = SurfaceSampler(mesh.v_pos, mesh.t_pos_idx)

    def __call__(self, ctx: StepContext) -> torch.Tensor | None:
        cfg = ctx.config
        if cfg.lambda_reg <= 0:
            return None
        at_p, at_q = surface_neighbours(ctx, self.sampler)
        return cfg.lambda_reg * ((at_p["albedo"] - at_q["albedo"]) ** 2).sum(-1).mean()


@dataclass
class OptimizeResult:
    """The trained field (on the device it was trained on), the per-step losses by term name
    (as Python floats, read back once when the run ended) and the run's wall time."""

    field: torch.nn.Module
    losses: list[dict[str, float]] = field(default_factory=list)
    seconds: float = 0.0


def optimize_field(
    field_: torch.nn.Module,
    mesh: RenderMesh,
    terms: Sequence,
    config: OptimizeConfig | None = None,
    schedule: Schedule | None = None,
    kinds: dict[str, str] | None = None,
    on_step: Callable[[int, int, dict[str, torch.Tensor]], None] | None = None,
) -> OptimizeResult:
    """Train a copy of ``field_`` on the mesh's device (the input is never changed: ComfyUI
    reuses cached outputs).

    Args:
        field_: a torch module following the :mod:`flashtex.field` protocol, on any device.
        mesh: the mesh to render; the run happens on its device.
        terms: loss terms; each has ``name`` and a kind (``kinds[name]``, default = its name:
            ``"recon"``, ``"sds"``, ``"reg"`` or ``"fill"``) that the ``schedule`` switches.
        schedule: which kinds run when (default: reconstruction and regulariser every step).
        on_step: called after each step with (step + 1, total, losses), the losses of the terms
            that ran as 0-dim tensors on the device (reading one waits for the device); an
            exception it raises (ComfyUI's interrupt) ends the loop and propagates to the caller.

    Returns:
        The trained copy and the per-step losses. Deterministic on CPU for a ``config.seed``.
    """
    config = config or OptimizeConfig()
    config.validate()
    schedule = schedule or Schedule()
    kinds = kinds or {}
    trained = copy.deepcopy(field_).to(mesh.device)
    trained.train()
    for p in trained.parameters():
        p.requires_grad_(True)
    opt = torch.optim.Adam(trained.parameters(), lr=config.lr, betas=(0.9, 0.99), eps=1e-15)
    gen = torch.Generator().manual_seed(config.seed)
    records: list[dict[str, torch.Tensor]] = []
    t0 = time.perf_counter()
    # Terms may draw from the global CPU RNG (a guidance adapter's model code): seed it too, and
    # leave the caller's state as it was.
    with torch.random.fork_rng(devices=[]):
        torch.default_generator.manual_seed(config.seed)
        for step in range(config.iterations):
            ctx = StepContext(step, trained, mesh, config, gen, schedule)
            opt.zero_grad(set_to_none=True)
            total = None
            record: dict[str, torch.Tensor] = {}
            active = [t for t in terms if schedule.active(kinds.get(t.name, t.name), step)]
            for term in active:
                points = term.request(ctx) if hasattr(term, "request") else None
                if points is not None:
                    ctx.cache.setdefault("requests", {})[term.name] = points
            for term in active:
                value = term(ctx)
                if value is None:
                    continue
                record[term.name] = value.detach()
                total = value if total is None else total + value
            if total is not None:
                total.backward()
                opt.step()
            records.append(record)
            if on_step is not None:
                on_step(step + 1, config.iterations, record)
    trained.eval()
    return OptimizeResult(trained, _read_back(records), time.perf_counter() - t0)


def _read_back(records: list[dict[str, torch.Tensor]]) -> list[dict[str, float]]:
    """The per-step loss tensors as floats, with one read-back from the device."""
    values = [v.float().reshape(()) for r in records for v in r.values()]
    flat = iter(torch.stack(values).tolist() if values else [])
    return [{k: next(flat) for k in r} for r in records]
