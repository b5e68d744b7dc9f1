"""SSIM losses over the pixels a mesh covers: of one render, and of a random render's two halves.

Images: (N, H, W, 3) float, display sRGB in [0, 1]; masks (N, H, W) bool, the pixels that count
(the background is zeroed before the windows see it). SSIM's windows are Gaussian, 11 taps at
sigma 1.5 with reflected borders, and its constants are (0.01)^2 and (0.03)^2, as
:func:`kornia.metrics.ssim`'s.
"""

from __future__ import annotations

import torch

C1, C2 = 0.01**2, 0.03**2
SIGMA = 1.5


def masked_ssim_loss(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor, window: int = 11) -> torch.Tensor:
    """1 - SSIM of (N, H, W, 3) images over the pixels in ``mask`` (N, H, W); background zeroed."""
    import kornia

    m = mask[..., None].float()
    ssim_map = kornia.metrics.ssim((a * m).permute(0, 3, 1, 2), (b * m).permute(0, 3, 1, 2), window)
    weight = mask[:, None].float().expand_as(ssim_map)
    return 1.0 - (ssim_map * weight).sum() / weight.sum().clamp(min=1.0)


def masked_pair_ssim_loss(
    a: torch.Tensor, b: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, window: int = 11
) -> torch.Tensor:
    """1 - SSIM of the mean of two independent random renders ``a``, ``b`` against ``target``,
    in a form whose mean over the renders' noise is the noise-free image's.

    A Monte Carlo render's local variance is the image's plus its noise's, so plain SSIM on the
    mean ``(a + b) / 2`` rewards a fit that is less noisy (on the sampled specular: less metal).
    SSIM is ``l * cs`` with ``1 - l = (mu_x - mu_t)^2 / (mu_x^2 + mu_t^2 + C1)`` and ``1 - cs =
    (sigma_x^2 - 2 sigma_xt + sigma_t^2) / (sigma_x^2 + sigma_t^2 + C2)``. Here the denominators
    are the target's alone, ``2 mu_t^2 + C1`` and ``2 sigma_t^2 + C2`` (equal to SSIM's where the
    render matches, so the two agree to second order there), and the numerators take ``mu_a
    mu_b`` for ``mu_x^2`` and the local covariance of ``a`` and ``b`` for ``sigma_x^2``: with
    independent noise each is unbiased, and so are ``1 - l`` and ``1 - cs``. (Debiasing only the
    moments inside SSIM's own ratio is not enough: a noisy denominator biases the ratio up,
    and the fit is then paid for noise.)

    Args:
        a, b: (N, H, W, 3) the two renders; target: (N, H, W, 3); mask: (N, H, W) bool.
        window: the Gaussian window's taps, odd.

    Returns:
        () the loss, 1 - the mean of ``l * cs`` over the ``mask`` pixels (channels averaged).
    """
    import kornia

    m = mask[..., None].to(a.dtype)
    x, y, t = ((v * m).permute(0, 3, 1, 2) for v in (a, b, target))
    kernel = kornia.filters.get_gaussian_kernel2d((window, window), (SIGMA, SIGMA)).to(a)

    def blur(v: torch.Tensor) -> torch.Tensor:
        return kornia.filters.filter2d(v, kernel, border_type="reflect")

    mu_x, mu_y, mu_t = blur(x), blur(y), blur(t)
    mu_mean = 0.5 * (mu_x + mu_y)
    var_image = blur(x * y) - mu_x * mu_y
    var_t = blur(t * t) - mu_t**2
    cov = 0.5 * (blur(x * t) + blur(y * t)) - mu_mean * mu_t
    luminance = 1.0 - (mu_x * mu_y - 2.0 * mu_mean * mu_t + mu_t**2) / (2.0 * mu_t**2 + C1)
    structure = 1.0 - (var_image - 2.0 * cov + var_t) / (2.0 * var_t + C2)
    ssim_map = luminance * structure
    weight = mask[:, None].to(a.dtype).expand_as(ssim_map)
    return 1.0 - (ssim_map * weight).sum() / weight.sum().clamp(min=1.0)
