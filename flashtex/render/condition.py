"""FlashTex's light-conditioning images, and the depth and normal conditions of stock ControlNets.

Each view is rendered with three preset materials (rough, half metal, smooth metal; white base
colour, docs/design.md) under the fixed light, and render ``k`` goes to channel ``k``: the image
LightControlNet was trained on, shaded with nvdiffrec's split sum
(:func:`flashtex.render.shading.shade_condition`). Images are ``(N, H, W, 3)`` float32 in [0, 1],
black background.
"""

from __future__ import annotations

import torch

from ..core.checks import check_choice
from .cameras import Cameras
from .gbuffer import MAX_RENDER_SIZE, RenderMesh, Surface, surface
from .shading import shade_condition
from .visibility import downsample

# (metallic, roughness) of the three preset materials, white base colour (docs/design.md).
CONDITION_MATERIALS = ((0.0, 1.0), (0.5, 0.5), (1.0, 0.0))


CONDITION_MODES = ("light", "depth", "normal")


def render_light_condition(
    mesh: RenderMesh,
    cameras: Cameras,
    light,
    height: int = 512,
    width: int = 512,
    mode: str = "light",
    supersample: int = 1,
    backend: str = "auto",
) -> torch.Tensor:
    """The conditioning images of FlashTex stage 1, one per camera: (N, H, W, 3) in [0, 1].

    Args:
        mode: ``"light"``: the mesh rendered under ``light`` with the three preset materials
            (metallic, roughness) = (0, 1), (0.5, 0.5), (1, 0) and white base colour; channel 0
            of each render goes to R, G, B; linear, clamped to [0, 1]. ``"depth"``: inverse depth,
            near bright (1), the farthest visible point 0.25, background 0, as SD1.5 depth
            ControlNets (MiDaS) expect. ``"normal"``: camera-space normals as 0.5 n + 0.5
            (x right = red, y up = green, towards the camera = blue), background black.
        supersample: render at this many times the resolution and box-filter down (edge AA).
    """
    check_choice("mode", mode, CONDITION_MODES)
    if supersample < 1:
        raise ValueError(f"supersample must be >= 1. Got {supersample}")
    if max(height, width) * supersample > MAX_RENDER_SIZE:
        raise ValueError(
            f"{height}x{width} at supersample {supersample} renders {height * supersample}x"
            f"{width * supersample} pixels per view, over the limit of {MAX_RENDER_SIZE}; lower one of them"
        )
    if len(cameras) > 1:  # one view at a time bounds memory to one view's buffers
        return torch.cat(
            [
                render_light_condition(mesh, cameras[i], light, height, width, mode, supersample, backend)
                for i in range(len(cameras))
            ]
        )
    s = int(supersample)
    image = condition_image(surface(mesh, cameras, height * s, width * s, backend), cameras, light, mode)
    return downsample(image, s) if s > 1 else image


def condition_image(surf: Surface, cameras: Cameras, light, mode: str = "light") -> torch.Tensor:
    """The conditioning image of :func:`render_light_condition` from an already rasterised
    ``surf`` (one per camera of ``cameras``): (N, H, W, 3) float32 in [0, 1]; no supersampling.

    The SDS loop rasterises each random view once and derives both the render and this image.
    Mode ``"light"`` shades with :func:`flashtex.render.shading.shade_condition` (FlashTex's training
    shading, not glTF's BRDF): LightControlNet expects exactly the images it was trained on.
    """
    check_choice("mode", mode, CONDITION_MODES)
    m = surf.mask[..., None].float()
    if mode == "light":
        # Shade only the covered pixels; the background stays black.
        n, v = surf.normals[surf.mask], surf.view_dirs[surf.mask]
        ones = torch.ones_like(n)
        image = n.new_zeros(*surf.mask.shape, 3)
        for c, (metallic, roughness) in enumerate(CONDITION_MATERIALS):
            rgb = shade_condition(n, v, ones, ones[:, :1] * metallic, ones[:, :1] * roughness, light)
            image[..., c][surf.mask] = rgb[:, 0]
    elif mode == "depth":
        image = _inverse_depth(surf.vis.depth, surf.mask)[..., None].expand(-1, -1, -1, 3)
    else:
        r = cameras.world_to_cam.to(surf.normals.device)[:, None, None, :3, :3]
        n_cam = (r @ surf.normals[..., None])[..., 0]
        image = (0.5 * n_cam + 0.5) * m
    return image.clamp(0.0, 1.0)


def _inverse_depth(depth: torch.Tensor, mask: torch.Tensor, far_value: float = 0.25) -> torch.Tensor:
    disparity = torch.where(mask, 1.0 / depth.clamp(min=1e-6), torch.zeros_like(depth))
    big = torch.finfo(depth.dtype).max
    lo = torch.where(mask, disparity, torch.full_like(depth, big)).flatten(1).amin(1)[:, None, None]
    hi = disparity.flatten(1).amax(1)[:, None, None]
    t = (disparity - lo) / (hi - lo).clamp(min=1e-12)
    return torch.where(mask, far_value + (1.0 - far_value) * t, torch.zeros_like(depth))
