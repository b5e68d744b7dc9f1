"""The reconstruction term: renders of the field at the reference cameras against the reference views.

Images: references are ComfyUI IMAGE tensors, (N, H, W, 3) float32 display sRGB in [0, 1];
renders are linear and converted to display sRGB (clamped) before comparison, on the pixels the
mesh covers only. Each step moves the cameras a little (:func:`jittered`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import torch
import torch.nn.functional as F

from ..core import draws
from ..core.checks import check_shape
from ..core.color import linear_to_display, srgb_to_linear_torch
from ..core.devices import concrete
from ..render.cameras import Cameras, orbit_tensors, turned_by_pixels
from ..render.gbuffer import Surface, surface
from ..render.occlusion import ViewOcclusion
from ..render.shading import perturb_normal, shade
from .config import OptimizeConfig
from .context import StepContext

_D = OptimizeConfig()  # the defaults

_log = logging.getLogger("flashtex")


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
    """weight * (L2 + ssim_weight * (1 - SSIM)) between renders and reference views.

    Args:
        references: (N, H, W, 3) display-sRGB reference views in [0, 1], one per camera, on any
            device; resized to the render resolution and moved to the mesh's device on first use.
        cameras: the N cameras the references were made from.
        light: the light they were made under, on the mesh's device.
        weight, ssim_weight: the term's weight (the paper's lambda_recon) and SSIM's share.
        jitter_deg, pixel_jitter: how far each step moves the cameras (:func:`jittered`).
        occlusion: shadow the renders by the mesh itself (:meth:`occlusion`), as a path tracer's
            or a camera's references are.

    The defaults are :class:`~flashtex.stage2.config.OptimizeConfig`'s (:meth:`from_config`).
    """

    name = "recon"
    kind = "recon"

    @classmethod
    def from_config(cls, references: torch.Tensor, cameras: Cameras, light, config: OptimizeConfig):
        """The term with the settings a run's config gives it."""
        return cls(
            references,
            cameras,
            light,
            weight=config.lambda_recon,
            ssim_weight=config.ssim_weight,
            jitter_deg=config.jitter_deg,
            pixel_jitter=config.pixel_jitter,
            occlusion=config.occlusion,
        )

    def __init__(
        self,
        references: torch.Tensor,
        cameras: Cameras,
        light,
        weight: float = _D.lambda_recon,
        ssim_weight: float = _D.ssim_weight,
        jitter_deg: float = _D.jitter_deg,
        pixel_jitter: float = _D.pixel_jitter,
        occlusion: bool = _D.occlusion,
    ) -> None:
        check_shape("references", references, ("N", "H", "W", 3))
        if references.shape[0] != len(cameras):
            raise ValueError(
                f"got {references.shape[0]} reference views for {len(cameras)} cameras; they must match "
                "(split a 2x2 sheet into 4 views with flashtex.render.sheet.split_grid)"
            )
        self.weight, self.ssim_weight = float(weight), float(ssim_weight)
        self.jitter_deg, self.pixel_jitter, self.use_occlusion = (
            float(jitter_deg),
            float(pixel_jitter),
            occlusion,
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
        cams = jittered(self.cameras, self.jitter_deg, ctx.generator, self.pixel_jitter, cfg.resolution)
        with torch.no_grad():
            surf = surface(ctx.mesh, cams, cfg.resolution, cfg.resolution, cfg.backend)
        light = self.light
        if self.use_occlusion:
            light = self.occlusion(ctx).light_for(surf.points, surf.mask)
        rgb, _ = render_field(ctx.field, surf, light)
        image = rgb.new_zeros(*surf.mask.shape, 3)
        image = image.masked_scatter(surf.mask[..., None].expand_as(image), linear_to_display(rgb))
        target = self.target(cfg.resolution, image.device)
        l2 = ((image - target) ** 2)[surf.mask].mean()
        loss = l2
        if self.ssim_weight > 0:
            loss = loss + self.ssim_weight * masked_ssim_loss(image, target, surf.mask)
        self.last_render = image.detach()
        return self.weight * loss
