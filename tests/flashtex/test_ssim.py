"""The SSIM losses: one render's, and the noise-free one of a random render's two halves."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from flashtex.stage2.ssim import masked_pair_ssim_loss, masked_ssim_loss


def smooth_image(g: torch.Generator, n: int = 2, size: int = 48) -> torch.Tensor:
    """(n, size, size, 3) in [0.2, 0.8]: blurred noise stretched to that range, structure at a
    few pixels' scale."""
    x = F.avg_pool2d(torch.rand(n, 3, size, size, generator=g), 5, 1, 2, count_include_pad=False)
    low, high = x.amin((1, 2, 3), keepdim=True), x.amax((1, 2, 3), keepdim=True)
    return (0.2 + 0.6 * (x - low) / (high - low)).permute(0, 2, 3, 1)


def test_the_pair_of_one_image_is_near_that_image_s_ssim():
    """Its denominators are the target's, so it is SSIM where the render is near the target."""
    g = torch.Generator().manual_seed(0)
    x, t = smooth_image(g), smooth_image(g)
    mask = torch.rand(2, 48, 48, generator=g) > 0.2
    near = t + 0.05 * torch.randn(t.shape, generator=g)
    for image, within in ((x, 0.02), (near, 0.06)):
        plain = float(masked_ssim_loss(image, t, mask))
        assert plain > 0.02
        assert float(masked_pair_ssim_loss(image, image, t, mask)) == pytest.approx(plain, rel=within)
    assert float(masked_pair_ssim_loss(t, t, t, mask)) == pytest.approx(0.0, abs=1e-5)


def test_the_pair_leaves_the_noise_out_and_a_noisy_fit_is_not_made_darker():
    """A render whose noise grows with its brightness, as a metal's sampled reflection does:
    a * s with the noise * s. Plain SSIM on the mean of two halves prefers it darker than the
    truth (less noise reads as more similar); the pair's SSIM keeps its minimum at s = 1."""
    g = torch.Generator().manual_seed(1)
    truth = smooth_image(g)
    mask = torch.ones(2, 48, 48, dtype=torch.bool)
    noise = [tuple(0.15 * torch.randn(truth.shape, generator=g) for _ in range(2)) for _ in range(8)]
    gains = np.linspace(0.5, 1.3, 17)
    plain, pair = [], []
    for s in gains:
        halves = [((truth + n1) * s, (truth + n2) * s) for n1, n2 in noise]
        plain.append(np.mean([float(masked_ssim_loss(0.5 * (a + b), truth, mask)) for a, b in halves]))
        pair.append(np.mean([float(masked_pair_ssim_loss(a, b, truth, mask)) for a, b in halves]))
    assert gains[int(np.argmin(pair))] == pytest.approx(1.0, abs=0.06)
    # at s = 1 the noise-free loss is 0: the pair is near it, plain SSIM far off
    assert pair[10] < 0.03 and plain[10] > 0.5
    assert gains[int(np.argmin(plain))] < 0.9


def test_the_reconstruction_term_takes_the_pair_s_ssim_for_two_renders():
    from flashtex.render.cameras import canonical_cameras
    from flashtex.stage2.reconstruction import ReconstructionTerm

    term = ReconstructionTerm(
        torch.zeros(1, 8, 8, 3), canonical_cameras()[:1], None, weight=1.0, ssim_weight=0.2
    )
    g = torch.Generator().manual_seed(2)
    truth, mask = smooth_image(g, 1, 16), torch.ones(1, 16, 16, dtype=torch.bool)
    a, b = (truth + 0.1 * torch.randn(truth.shape, generator=g) for _ in range(2))
    l2 = float(((a - truth) * (b - truth)).mean())
    expected = l2 + 0.2 * float(masked_pair_ssim_loss(a, b, truth, mask))
    assert float(term._loss(0.5 * (a + b), truth, mask, (a, b))) == pytest.approx(expected, rel=1e-5)
