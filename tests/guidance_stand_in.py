"""A stand-in for the diffusion model behind :class:`flashtex.stage2.sds.Guidance`, for library tests.

:class:`PoolGuidance` "encodes" by an 8x average pool (4 channels: RGB and luminance) and
returns a denoising residual that depends on the latents, the time and the control image, all differentiable
and device-generic; the real ComfyUI adapter is tested in tests/nodes/test_guidance.py.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


class PoolGuidance:
    """Latents = 8x average pool of the image (4 channels: RGB and luminance)."""

    def __init__(self) -> None:
        self.calls: list[dict] = []

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        x = F.avg_pool2d(images.movedim(-1, 1), 8)
        return torch.cat([x, x.mean(1, keepdim=True)], 1)

    def residual(self, latents, sigma, noise, control_image, control_strength, view_names):
        self.calls.append(
            {"sigma": sigma, "strength": control_strength, "names": view_names, "image": control_image}
        )
        out = 0.5 * latents - 0.1 + 0.0 * noise
        if control_image is not None:
            hint = F.avg_pool2d(control_image.movedim(-1, 1), 8)
            out = out + control_strength * torch.cat([hint, hint[:, :1]], 1)
        return out
