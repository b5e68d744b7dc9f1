"""Score distillation (SDS) of FlashTex stage 2: a diffusion model's view of random renders.

Each SDS step renders the texture field at a batch of views (three of four steps random views,
one of four the canonical ones) under the environment light turned by a random angle, renders
the ControlNet's conditioning image for exactly those views and that light, encodes the renders
to latents, noises them at a diffusion time ``t`` that falls linearly from ``t_max`` to
``t_min`` over the run, and asks the guidance how far its denoised prediction is from the
latents. The loss pulls the latents along ``w(t) (eps_pred - eps)`` (Poole et al. 2022) with
``w(t) = sqrt(abar) (1 - abar)``, the gradient clipped elementwise (docs/design.md; the
official code's settings).

One formulation serves every model family. The noise level is a reference sigma on SD1.5's
schedule (:mod:`flashtex.stage2.noise_level`); the guidance noises the latents ``z`` to the same
signal-to-noise ratio with the model's own noise scaling and returns ``(z - x0_hat) / sigma``,
the denoiser's error in units of the noise. For a noise-predicting model that is exactly
``eps_pred - eps``; for a rectified flow (SD3, Flux) it is ``(1 - s)`` times the velocity
residual ``v_pred - (eps - z)`` of rectified-flow score distillation, so at equal
signal-to-noise every family pulls the latents with the same weight.

The diffusion model stays behind :class:`Guidance`; nothing here knows ComfyUI. Conventions:
renders are (B, H, W, 3) float32 display sRGB in [0, 1] on a black background (as the
conditioning images); ``t`` is the time on SD1.5's schedule in (0, 1), whatever the model;
cameras as in :mod:`flashtex.render.cameras` (azimuth 0 = front, on +Z). Renders and conditioning
images are made on the mesh's device; views, light turns and noise are drawn from the run's CPU
generator (:mod:`flashtex.core.draws`) and the noise is moved to the latents' device.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import torch
import torch.nn.functional as F

from ..core import draws
from ..core.checks import check_choice
from ..core.color import linear_to_display
from ..core.settings import check_settings, setting
from ..render.cameras import Cameras, canonical_cameras, sample_cameras
from ..render.condition import CONDITION_MODES, condition_image
from ..render.gbuffer import surface
from .context import StepContext
from .noise_level import alpha_bar, reference_sigma
from .reconstruction import render_field
from .schedule import Schedule

SHADINGS = ("pbr", "albedo")
VIEW_NAMES = ("front", "side", "back")
VIEW_PROMPT = "{prompt}, {view} view"  # the per-view prompt of the official code


def view_prompts(prompt: str) -> dict[str, str]:
    """The text of each view's prompt, by :data:`VIEW_NAMES` ("a chair, front view", ...).

    Example:
        >>> view_prompts(" a chair ")["back"]
        'a chair, back view'
    """
    return {name: VIEW_PROMPT.format(prompt=prompt.strip(), view=name) for name in VIEW_NAMES}


def shading_for(condition_mode: str | None) -> str:
    """The shading an SDS render needs beside a ControlNet showing ``condition_mode``.

    LightControlNet (``"light"``) and no ControlNet judge the render under light, so it is shaded
    (``"pbr"``): that is what makes the texture relightable. A depth or normal ControlNet sees
    only geometry, and renders of plain base colour (``"albedo"``) are the paper's faster variant.
    """
    return "pbr" if condition_mode in (None, "light") else "albedo"


class Guidance(Protocol):
    """What SDS needs from a diffusion model (adapters: ``nodes/_guidance.py``)."""

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """(B, H, W, 3) display sRGB in [0, 1] -> (B, C, h, w) float32 latents in the space the
        denoiser works in; differentiable with respect to ``images``."""
        ...

    def residual(
        self,
        latents: torch.Tensor,
        sigma: float,
        noise: torch.Tensor,
        control_image: torch.Tensor | None,
        control_strength: float,
        view_names: list[str] | None,
    ) -> torch.Tensor:
        """The guided denoiser's error ``(latents - x0_pred) / sigma`` for ``latents`` noised with
        ``noise`` (both (B, C, h, w), or (B, C, T, h, w) for a video VAE's latents) to the
        signal-to-noise ratio ``1 / sigma^2`` (``sigma`` a reference sigma,
        :func:`flashtex.stage2.noise_level.reference_sigma`), with the ControlNet (if any) shown
        ``control_image`` (B, H, W, 3) in [0, 1] at ``control_strength``; ``view_names`` picks a
        per-view prompt (one of :data:`VIEW_NAMES` each) or None. For a noise-predicting model
        this is ``eps_pred - noise``. Returns float32 of the latents' shape; no gradient."""
        ...


@dataclass(frozen=True)
class SDSConfig:
    """SDS settings; defaults are the paper's / the official code's (docs/design.md).

    Attributes:
        condition_mode: the conditioning image the ControlNet takes (``"light"``, ``"depth"``,
            ``"normal"``, from :data:`flashtex.render.condition.CONDITION_MODES`) or None without one.
        shading: ``"pbr"`` renders under the light (relightable), ``"albedo"`` renders base
            colour only (the faster depth-ControlNet variant).
        canonical_every: every n-th SDS step uses the canonical views (4: a quarter of them).
    """

    cfg: float = setting(
        50.0, low=1.0, high=200.0, paper=50.0, term="sds", widget={"step": 0.5},
        tooltip="SDS guidance scale (paper: 50); 1 for guidance-distilled models (FLUX.1 [dev]: set "
        "FluxGuidance).",
    )  # fmt: skip
    lambda_sds: float = setting(1.0, low=0.0, high=1e4, term="sds", tooltip="Weight of the SDS loss.")
    t_max: float = setting(
        0.1, low=0.001, high=0.999, paper=0.1, term="sds", widget={"step": 0.001},
        tooltip="Noise at the first SDS step (time on SD1.5's schedule; paper: 0.1).",
    )  # fmt: skip
    t_min: float = setting(
        0.02, low=0.001, high=0.999, paper=0.02, term="sds", widget={"step": 0.001},
        tooltip="Noise at the last step (paper: 0.02).",
    )  # fmt: skip
    grad_clip: float = setting(
        0.1, low=0.0, high=10.0, paper=0.1, term="sds", widget={"step": 0.01},
        tooltip="Elementwise bound of the SDS gradient on the latents (paper: 0.1); 0: none.",
    )  # fmt: skip
    control_strength_start: float = setting(
        1.0, low=0.0, high=2.0, paper=1.0, term="sds", widget={"step": 0.01},
        tooltip="ControlNet strength at the first SDS step; it falls linearly to the end value.",
    )  # fmt: skip
    control_strength_end: float = setting(
        0.0, low=0.0, high=2.0, paper=0.0, term="sds", widget={"step": 0.01},
        tooltip="ControlNet strength at the last SDS step (paper: 0).",
    )  # fmt: skip
    batch_size: int = setting(4, low=1, high=16, paper=4, term="sds", tooltip="Views per SDS step.")
    canonical_every: int = setting(
        4, low=0, high=1000, term="sds", tooltip="Every n-th SDS step takes the canonical views (0: never)."
    )
    elevation_std_deg: float = setting(
        15.0, low=0.0, high=90.0, term="sds", tooltip="Spread of the random views' elevation, degrees."
    )
    distance_range: tuple[float, float] = (4.0, 5.0)
    fov_range_deg: tuple[float, float] = (20.0, 30.0)
    condition_mode: str | None = "light"
    shading: str = "pbr"
    view_prompts: bool = False

    @staticmethod
    def for_condition(condition_mode: str | None, **settings) -> SDSConfig:
        """The settings for a ControlNet showing ``condition_mode`` (or None): the shading follows
        the mode (:func:`shading_for`); ``settings`` are the other fields."""
        return SDSConfig(condition_mode=condition_mode, shading=shading_for(condition_mode), **settings)

    def validate(self) -> None:
        """Raise ValueError for a field outside its declared range, or ``t_min`` above ``t_max``."""
        check_settings(self)
        if not self.t_min <= self.t_max:
            raise ValueError(f"need t_min <= t_max. Got t_min={self.t_min}, t_max={self.t_max}")
        if self.condition_mode is not None:
            check_choice("condition_mode", self.condition_mode, CONDITION_MODES)
        check_choice("shading", self.shading, SHADINGS)


def annealed(progress: float, start: float, end: float) -> float:
    """Linear from ``start`` at progress 0 to ``end`` at progress 1 (progress clamped to [0, 1]).

    Example:
        >>> round(annealed(0.5, 0.1, 0.02), 6)
        0.06
    """
    p = min(max(progress, 0.0), 1.0)
    return start + (end - start) * p


def sds_weight(alpha_bar: float) -> float:
    """w(t) = sqrt(abar) (1 - abar), the official code's weighting.

    Raises:
        ValueError: ``alpha_bar`` outside (0, 1].
    """
    if not 0.0 < alpha_bar <= 1.0:
        raise ValueError(f"alpha_bar must be in (0, 1]. Got {alpha_bar}")
    return math.sqrt(alpha_bar) * (1.0 - alpha_bar)


def view_names(cameras: Cameras) -> list[str]:
    """Per camera: "front" within 45 deg of azimuth 0, "back" within 45 deg of 180, else "side"."""
    az = torch.remainder(cameras.azimuth_deg + 180.0, 360.0) - 180.0  # (-180, 180]
    names = []
    for a in az.abs().tolist():
        names.append("front" if a < 45.0 else "back" if a > 135.0 else "side")
    return names


def sds_loss(latents: torch.Tensor, residual: torch.Tensor, weight: float, grad_clip: float) -> torch.Tensor:
    """A scalar whose gradient with respect to ``latents`` is ``clip(w residual) / B``.

    Args:
        latents: (B, ...) with gradient; residual: the guidance's ``(latents - x0_pred) / sigma``
            (``eps_pred - eps`` for a noise-predicting model), same shape, no gradient needed.
        weight: w(t) (:func:`sds_weight`).
        grad_clip: elementwise bound of the gradient, 0 for none.

    Returns:
        () float32 scalar (NaN/inf in the residual count as 0).

    Raises:
        ValueError: the shapes differ.
    """
    if latents.shape != residual.shape:
        raise ValueError(
            f"latents and residual need one shape. Got {tuple(latents.shape)}, {tuple(residual.shape)}"
        )
    grad = weight * residual.float().to(latents.device)
    grad = torch.nan_to_num(grad, nan=0.0, posinf=0.0, neginf=0.0)
    if grad_clip > 0:
        grad = grad.clamp(-grad_clip, grad_clip)
    target = (latents.float() - grad).detach()
    return 0.5 * F.mse_loss(latents.float(), target, reduction="sum") / latents.shape[0]


class SDSTerm:
    """lambda_sds * SDS loss at random views, a :class:`flashtex.stage2.context.LossTerm` of kind "sds".

    Args:
        guidance: the diffusion model (:class:`Guidance`).
        light: the environment light (:class:`flashtex.light.prefiltered.EnvironmentLight`); each step
            turns it by U(0, 360) degrees about +Y.
        config: :class:`SDSConfig`.
        canonical: the views of the canonical steps (default FlashTex's four).

    After each call, ``last_render`` holds the (B, H, W, 3) render and ``last_condition`` the
    conditioning images, both detached, and ``last_t`` the diffusion time used.
    """

    name = "sds"
    kind = "sds"

    def __init__(
        self, guidance: Guidance, light, config: SDSConfig | None = None, canonical: Cameras | None = None
    ) -> None:
        self.guidance = guidance
        self.light = light
        self.config = config or SDSConfig()
        self.config.validate()
        self.canonical = canonical if canonical is not None else canonical_cameras()
        self.calls = 0
        self.last_render: torch.Tensor | None = None
        self.last_condition: torch.Tensor | None = None
        self.last_t: float | None = None

    def cameras(self, call: int, generator: torch.Generator) -> Cameras:
        """The views of the ``call``-th SDS step: canonical every ``canonical_every``-th, else
        random (CPU cameras; the renderer moves them)."""
        cfg = self.config
        seed = draws.integer(generator, 2**31 - 1)
        if cfg.canonical_every and call % cfg.canonical_every == cfg.canonical_every - 1:
            return self.canonical
        return sample_cameras(
            cfg.batch_size,
            seed,
            elevation_std_deg=cfg.elevation_std_deg,
            distance_range=cfg.distance_range,
            fov_range_deg=cfg.fov_range_deg,
        )

    def progress(self, ctx: StepContext) -> float:
        """Fraction of the SDS part of the run done: 0 at the end of warm-up, 1 at the last step
        (:meth:`flashtex.stage2.schedule.Schedule.progress`)."""
        return (ctx.schedule or Schedule()).progress(ctx.step, ctx.config.iterations)

    def render(self, ctx: StepContext, cameras: Cameras, light) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The field at ``cameras`` ((B, H, W, 3) display sRGB, with gradient) and the condition."""
        cfg, res = self.config, ctx.config.resolution
        with torch.no_grad():
            surf = surface(ctx.mesh, cameras, res, res, ctx.config.backend)
            condition = None
            if cfg.condition_mode:
                condition = condition_image(surf, cameras, light, cfg.condition_mode)
        if cfg.shading == "pbr":
            rgb, _ = render_field(ctx.field, surf, light)
        else:
            rgb = ctx.field(surf.points[surf.mask])["albedo"]
        image = rgb.new_zeros(*surf.mask.shape, 3)
        image = image.masked_scatter(surf.mask[..., None].expand_as(image), linear_to_display(rgb))
        return image, condition

    def __call__(self, ctx: StepContext) -> torch.Tensor | None:
        cfg = self.config
        if cfg.lambda_sds <= 0:
            return None
        call, self.calls = self.calls, self.calls + 1
        cameras = self.cameras(call, ctx.generator)
        light = self.light.rotated(draws.uniform(ctx.generator, 0.0, 360.0))
        image, condition = self.render(ctx, cameras, light)
        latents = self.guidance.encode(image)
        progress = self.progress(ctx)
        t = annealed(progress, cfg.t_max, cfg.t_min)
        strength = annealed(progress, cfg.control_strength_start, cfg.control_strength_end)
        noise = draws.normal(latents.shape, ctx.generator, latents.device)
        names = view_names(cameras) if cfg.view_prompts else None
        sigma = reference_sigma(t)
        with torch.no_grad():
            residual = self.guidance.residual(latents.detach(), sigma, noise, condition, strength, names)
        self.last_render, self.last_condition, self.last_t = image.detach(), condition, t
        weight = sds_weight(alpha_bar(sigma))
        return cfg.lambda_sds * sds_loss(latents, residual, weight, cfg.grad_clip)
