"""The reconstruction term: renders of the field at the reference cameras against the reference views.

Images: references are ComfyUI IMAGE tensors, (N, H, W, 3) float32 display sRGB in [0, 1];
renders are linear and converted to display sRGB (clamped) before comparison, on the pixels the
mesh covers only, and of those only where the views' masks (N, H, W) float in [0, 1], thresholded
at 0.5 at the render size, say the view shows the object. Each step moves the cameras a little
(:func:`jittered`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import torch
import torch.nn.functional as F

from ..core import draws
from ..core.checks import check_choice, check_shape
from ..core.color import linear_to_display, srgb_to_linear_torch
from ..core.devices import concrete
from ..core.stage_times import STAGE_MESSAGES
from ..render.cameras import Cameras, jittered
from ..render.gbuffer import Surface, surface
from ..render.occlusion import ShadowMaps, ViewOcclusion
from ..render.sampled_specular import SampledSpecular, ViewRadiance, blocker_for
from ..render.shading import perturb_normal, shade
from .config import SPECULAR_MODELS, SPECULAR_SSIM, OptimizeConfig
from .context import StepContext
from .pixel_tiles import PixelTiles

_D = OptimizeConfig()  # the defaults

_log = logging.getLogger("flashtex")


def render_field(
    field: Callable,
    surf: Surface,
    light,
    use_bump: bool = True,
    specular: SampledSpecular | None = None,
    shift: torch.Tensor | None = None,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Shade the field at the visible pixels of ``surf``.

    Args:
        field, surf, light: the material field, what the pixels see, the light (the environment
            or an :class:`~flashtex.render.occlusion.OccludedLight` for them).
        use_bump: apply the field's normal map.
        specular: the mesh in the way of the specular (``OptimizeConfig.specular="sampled"``),
            with ``shift`` (2,) the step's random shift of its samples; None: the split sum.

    Returns:
        (M, 3) linear radiance of the M covered pixels (in ``surf.mask`` order) and the field's
        material outputs for them.
    """
    pts = surf.points[surf.mask]
    material = field(pts)
    n = surf.normals[surf.mask]
    if use_bump and surf.tangents is not None:
        n = perturb_normal(n, surf.tangents[surf.mask], material["normal"])
    view = surf.view_dirs[surf.mask]
    if specular is not None:
        rgb = specular.shade(pts, surf.normals[surf.mask], n, view, material, light, shift)
    else:
        rgb = shade(n, view, material["albedo"], material["metallic"], material["roughness"], light)
    return rgb, material


def view_masks(
    references: torch.Tensor, masks: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``(rgb, masks)`` of reference views that may carry alpha.

    Args:
        references: (N, H, W, 3) or (N, H, W, 4) in [0, 1]; a fourth channel is alpha.
        masks: (N, H, W) or (1, H, W) in [0, 1] (1: the pixel shows the object), or None.

    Returns:
        (N, H, W, 3) colour and (N, H, W) float32 masks, the product of the alpha and ``masks``,
        or None when neither was given.

    Raises:
        ValueError: masks of another size or count than the views.
    """
    check_shape("references", references, ("N", "H", "W", "C"))
    n, h, w, c = references.shape
    if c not in (3, 4):
        raise ValueError(f"reference views need 3 channels (RGB) or 4 (RGBA). Got {c}")
    alpha = references[..., 3].float() if c == 4 else None
    if masks is not None:
        check_shape("masks", masks, ("M", "H", "W"))
        if tuple(masks.shape[1:]) != (h, w) or masks.shape[0] not in (1, n):
            raise ValueError(
                f"got {masks.shape[0]} masks of {masks.shape[2]}x{masks.shape[1]} for {n} views of {w}x{h}; "
                "give one mask a view (or one for all) the size of the views"
            )
        masks = masks.to(references.device).float().expand(n, h, w)
        alpha = masks if alpha is None else alpha * masks
    return references[..., :3], None if alpha is None else alpha.clamp(0, 1).contiguous()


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
        weight, ssim_weight: the term's weight (the paper's lambda_recon) and SSIM's share (None:
            the specular's, :data:`~flashtex.stage2.config.SPECULAR_SSIM`).
        jitter_deg, pixel_jitter: how far each step moves the cameras (:func:`jittered`).
        occlusion: shadow the renders by the mesh itself (:meth:`occlusion`), as a path tracer's
            or a camera's references are.
        pixel_fraction: the share of the views' pixels a step shades, in (0, 1]: below 1, random
            tiles (:class:`~flashtex.stage2.pixel_tiles.PixelTiles`); 1, every pixel.
        specular, specular_samples: ``"split_sum"``, or ``"sampled"``: the mesh in the way of each
            pixel's specular lobe, found by that many samples a step
            (:class:`~flashtex.render.sampled_specular.SampledSpecular`).
        masks: (N, H, W) float in [0, 1], the pixels of each view that count (alpha, or a
            MASK), or None: every pixel the mesh covers counts.

    The defaults are :class:`~flashtex.stage2.config.OptimizeConfig`'s (:meth:`from_config`).
    """

    name = "recon"
    kind = "recon"

    @classmethod
    def from_config(
        cls, references: torch.Tensor, cameras: Cameras, light, config: OptimizeConfig, masks=None
    ):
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
            pixel_fraction=config.fraction,
            specular=config.specular,
            specular_samples=config.specular_samples,
            masks=masks,
        )

    def __init__(
        self,
        references: torch.Tensor,
        cameras: Cameras,
        light,
        weight: float = _D.lambda_recon,
        ssim_weight: float | None = None,
        jitter_deg: float = _D.jitter_deg,
        pixel_jitter: float = _D.pixel_jitter,
        occlusion: bool = _D.occlusion,
        pixel_fraction: float = 1.0,
        specular: str = _D.specular,
        specular_samples: int = _D.specular_samples,
        masks: torch.Tensor | None = None,
    ) -> None:
        check_shape("references", references, ("N", "H", "W", 3))
        if masks is not None:
            check_shape("masks", masks, (references.shape[0], references.shape[1], references.shape[2]))
        if references.shape[0] != len(cameras):
            raise ValueError(
                f"got {references.shape[0]} reference views for {len(cameras)} cameras; they must match "
                "(split a 2x2 sheet into 4 views with flashtex.render.sheet.split_grid)"
            )
        check_choice("specular", specular, SPECULAR_MODELS)
        self.weight = float(weight)
        self.ssim_weight = SPECULAR_SSIM[specular] if ssim_weight is None else float(ssim_weight)
        self.jitter_deg, self.pixel_jitter, self.use_occlusion = (
            float(jitter_deg),
            float(pixel_jitter),
            occlusion,
        )
        self.references = references.float().clamp(0, 1)
        self.masks = None if masks is None else masks.float().clamp(0, 1)
        self._masks: dict[tuple[int, torch.device], torch.Tensor] = {}
        self.cameras = cameras.to("cpu")
        self.light = light
        self._resized: dict[tuple[int, torch.device], torch.Tensor] = {}
        self._occlusion: dict[tuple[int, torch.device], ViewOcclusion] = {}
        self.pixel_fraction = float(pixel_fraction)
        self._tiles: dict[tuple[int, torch.device], tuple[PixelTiles, torch.Tensor, torch.Tensor]] = {}
        self._tile_masks: dict[tuple[int, torch.device], torch.Tensor] = {}
        self.last_render: torch.Tensor | None = None
        self.specular, self.specular_samples = specular, int(specular_samples)
        self._sampled: dict[tuple[int, torch.device], SampledSpecular] = {}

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

    def counted(self, res: int, device: torch.device | str = "cpu") -> torch.Tensor | None:
        """(N, res, res) bool: the pixels the views' masks count at the render size (cached),
        or None without masks."""
        if self.masks is None:
            return None
        key = (res, concrete(device))
        if key not in self._masks:
            m = self.masks.to(device)[:, None]
            if m.shape[-1] != res or m.shape[-2] != res:
                m = F.interpolate(m, size=(res, res), mode="bilinear", antialias=True, align_corners=False)
            self._masks[key] = m[:, 0] > 0.5
        return self._masks[key]

    def _counted(self, mask: torch.Tensor, res: int) -> torch.Tensor:
        """``mask`` (N, res, res) of covered pixels, less those the views' masks do not count."""
        counted = self.counted(res, mask.device)
        return mask if counted is None else mask & counted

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
                counted = self._counted(surf.mask, cfg.resolution)
                shown = target[counted] if bool(counted.any()) else target[surf.mask]
                indirect = srgb_to_linear_torch(shown).mean(0)
            self._occlusion[key] = ViewOcclusion(
                ctx.mesh, cams, cfg.resolution, self.light, indirect, backend=cfg.backend, surf=surf
            )
            _log.info(STAGE_MESSAGES["shadows"], len(cams), time.perf_counter() - t0)
        return self._occlusion[key]

    def sampled_specular(self, ctx: StepContext) -> SampledSpecular:
        """The mesh in the way of the specular (``specular="sampled"``), made on first use: rays
        (Embree, on the CPU) or the shadow maps, and what the unjittered reference views see as
        the radiance of the parts that block the sky (the mean of the views where none does)."""
        cfg = ctx.config
        key = (cfg.resolution, ctx.mesh.device)
        if key not in self._sampled:
            target = self.target(cfg.resolution, ctx.mesh.device)
            cams = self.cameras.to(ctx.mesh.device)
            with torch.no_grad():
                surf = surface(ctx.mesh, cams, cfg.resolution, cfg.resolution, cfg.backend)
                linear = srgb_to_linear_torch(target)
                counted = self._counted(surf.mask, cfg.resolution)
                fallback = linear[counted if bool(counted.any()) else surf.mask].mean(0)
            if self.use_occlusion:
                blocker = blocker_for(ctx.mesh, lambda: self.occlusion(ctx).shadows)
            else:
                blocker = blocker_for(ctx.mesh, lambda: ShadowMaps(ctx.mesh, backend=cfg.backend))
            views = ViewRadiance(cams, surf.vis.depth, linear, fallback)
            self._sampled[key] = SampledSpecular(self.light, blocker, views, self.specular_samples)
            _log.info("specular: %d lobe samples a pixel a step, blocked by %s", self.specular_samples,
                      type(blocker).__name__)  # fmt: skip
        return self._sampled[key]

    def tiles(self, ctx: StepContext) -> tuple[PixelTiles, torch.Tensor, torch.Tensor]:
        """The pixel sampler of this resolution and device, and the (N H W + 1, 3) flat target
        and preview canvas it cuts tiles from (their last row: what lies outside the windows)."""
        cfg = ctx.config
        key = (cfg.resolution, ctx.mesh.device)
        if key not in self._tiles:
            sampler = PixelTiles(
                ctx.mesh, self.cameras, cfg.resolution, self.pixel_fraction, self.jitter_deg,
                self.pixel_jitter, cfg.backend,
            )  # fmt: skip
            target = self.target(cfg.resolution, ctx.mesh.device).reshape(-1, 3)
            target = torch.cat([target, target.new_zeros(1, 3)])
            self._tiles[key] = (sampler, target, torch.zeros_like(target))
            counted = self.counted(cfg.resolution, ctx.mesh.device)
            if counted is not None:
                self._tile_masks[key] = torch.cat([counted.reshape(-1), counted.new_zeros(1)])
        return self._tiles[key]

    def __call__(self, ctx: StepContext) -> torch.Tensor:
        if self.pixel_fraction < 1.0:
            return self._tiled(ctx)
        cfg = ctx.config
        cams = jittered(self.cameras, self.jitter_deg, ctx.generator, self.pixel_jitter, cfg.resolution)
        with torch.no_grad():
            surf = surface(ctx.mesh, cams, cfg.resolution, cfg.resolution, cfg.backend)
        light = self.light
        if self.use_occlusion:
            light = self.occlusion(ctx).light_for(surf.points, surf.mask)
        image, second = self._render(ctx, surf, light)
        self.last_render = image.detach()
        mask = self._counted(surf.mask, cfg.resolution)
        return self._loss(image, self.target(cfg.resolution, image.device), mask, second)

    def _tiled(self, ctx: StepContext) -> torch.Tensor:
        """The loss on this step's random tiles; the preview is a canvas the tiles are painted on."""
        sampler, target, canvas = self.tiles(ctx)
        batch = sampler.draw(ctx.generator)
        light = self.light
        if self.use_occlusion:
            light = self.occlusion(ctx).light_for(batch.surf.points, batch.surf.mask, batch.views)
        image, second = self._render(ctx, batch.surf, light)
        with torch.no_grad():
            batch.put(canvas, image)
        n, r = len(self.cameras), ctx.config.resolution
        self.last_render = canvas[:-1].reshape(n, r, r, 3)
        mask = batch.surf.mask
        if self.masks is not None:
            flat = self._tile_masks[(ctx.config.resolution, ctx.mesh.device)]
            mask = mask & flat[batch.pixels]
        return self._loss(image, batch.gather(target), mask, second)

    def _render(
        self, ctx: StepContext, surf: Surface, light
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor] | None]:
        """(B, H, W, 3) display-sRGB render of the field on ``surf``, black where nothing is, and
        with the sampled specular the two independent renders it is the mean of (None with the
        split sum).

        The sampled specular is a random estimate, and the mean square of a random image against
        the target is the square of its bias plus its variance: fitted as it is, the field would
        learn to be less noisy (less metal) rather than right. Two estimates from independent
        halves of the samples give ``(a - t)(b - t)``, whose mean is the square of the bias alone.
        """
        if self.specular != "sampled":
            rgb, _ = render_field(ctx.field, surf, light)
            return self._image(surf, rgb), None
        specular = self.sampled_specular(ctx)
        shifts = draws.rand((2, 2), ctx.generator, surf.points.device)
        rgb, _ = render_field(ctx.field, surf, light, specular=specular, shift=shifts)
        a, b = (self._image(surf, x) for x in rgb)
        return 0.5 * (a + b), (a, b)

    @staticmethod
    def _image(surf: Surface, rgb: torch.Tensor) -> torch.Tensor:
        image = rgb.new_zeros(*surf.mask.shape, 3)
        return image.masked_scatter(surf.mask[..., None].expand_as(image), linear_to_display(rgb))

    def _loss(
        self,
        image: torch.Tensor,
        target: torch.Tensor,
        mask: torch.Tensor,
        pair: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """weight * (L2 + ssim_weight * (1 - SSIM)) over the ``mask`` pixels; 0 when there are none.
        With ``pair`` (two independent renders whose mean is ``image``) the L2 is ``(a - t)(b - t)``."""
        m = mask[..., None].to(image.dtype)
        if pair is None:
            l2 = (((image - target) ** 2) * m).sum() / (3.0 * m.sum()).clamp(min=1.0)
        else:
            l2 = (((pair[0] - target) * (pair[1] - target)) * m).sum() / (3.0 * m.sum()).clamp(min=1.0)
        loss = l2
        if self.ssim_weight > 0:
            loss = loss + self.ssim_weight * masked_ssim_loss(image, target, mask)
        return self.weight * loss
