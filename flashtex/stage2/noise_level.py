"""The noise level of an SDS step, on one scale for every diffusion model family.

FlashTex's settings (t from 0.1 down to 0.02, w(t) = sqrt(abar) (1 - abar)) are stated on SD1.5's
schedule. Other families noise differently: SDXL shares SD1.5's discrete schedule, SD3 and Flux
are rectified flows whose time is shifted by a factor that depends on the model (and, for Flux,
on the image size). What is common to all of them is the signal-to-noise ratio of the noised
latent. So the pack states the noise level once, as a *reference sigma*: the sigma of SD1.5's
schedule at time ``t``, where the noised latent is ``z + sigma * eps`` (signal-to-noise
``1 / sigma^2``). Each model is then noised to that same ratio with its own noise scaling: a flow
model's ``(1 - s) z + s eps`` has the ratio ``((1 - s) / s)^2``, so ``s = sigma / (1 + sigma)``
(:func:`sigma_matching`, which finds it for any monotone noise scaling).

The reference schedule is ComfyUI's ``ModelSamplingDiscrete`` with SD1.5's settings: 1000 steps
of betas linear in sqrt from sqrt(0.00085) to sqrt(0.012), sigma = sqrt((1 - abar) / abar), and
``t`` mapped to step ``t * 999`` with log-sigma interpolated between steps (what its
``percent_to_sigma(1 - t)`` gives).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache

BETA_START, BETA_END, STEPS = 0.00085, 0.012, 1000


@lru_cache(maxsize=1)
def _log_sigmas() -> tuple[float, ...]:
    b0, b1 = math.sqrt(BETA_START), math.sqrt(BETA_END)
    abar, out = 1.0, []
    for i in range(STEPS):
        beta = (b0 + (b1 - b0) * i / (STEPS - 1)) ** 2
        abar *= 1.0 - beta
        out.append(0.5 * math.log((1.0 - abar) / abar))
    return tuple(out)


def reference_sigma(t: float) -> float:
    """The reference sigma at diffusion time ``t`` in (0, 1): SD1.5's schedule at step ``t * 999``.

    The noised latent at this level is ``z + sigma * eps`` (EPS terms), so its signal fraction is
    ``abar = 1 / (1 + sigma^2)``.

    Raises:
        ValueError: ``t`` outside (0, 1).

    Example:
        >>> round(reference_sigma(0.1), 4), round(reference_sigma(0.02), 4)
        (0.3437, 0.1379)
    """
    if not 0.0 < t < 1.0:
        raise ValueError(f"t must be in (0, 1). Got {t}")
    logs = _log_sigmas()
    step = t * (STEPS - 1)
    low = int(math.floor(step))
    high = min(low + 1, STEPS - 1)
    w = step - low
    return math.exp((1.0 - w) * logs[low] + w * logs[high])


def alpha_bar(sigma: float) -> float:
    """The signal fraction ``1 / (1 + sigma^2)`` of a reference sigma.

    Example:
        >>> alpha_bar(0.75)
        0.64
    """
    return 1.0 / (1.0 + sigma * sigma)


def sigma_matching(
    noise_to_signal: Callable[[float], float], sigma_ref: float, sigma_min: float, sigma_max: float
) -> float:
    """The sigma of a model whose noised latent has the reference's signal-to-noise ratio.

    Args:
        noise_to_signal: the model's ratio of noise to signal coefficient at its own sigma (EPS:
            ``sigma``; a rectified flow: ``s / (1 - s)``); increasing in sigma, ``inf`` where the
            signal is gone.
        sigma_ref: the reference sigma (:func:`reference_sigma`), > 0.
        sigma_min, sigma_max: the model's sigma range; the answer is clamped to it.

    Returns:
        The model's sigma, found by bisection in log space to a relative 1e-12 (exact where
        ``noise_to_signal(sigma_ref) == sigma_ref``, as for EPS and v-prediction models).

    Example:
        >>> round(sigma_matching(lambda s: s / (1 - s), 1.0, 1e-4, 0.999), 9)  # flow: s = 1 / 2
        0.5
    """
    if not sigma_ref > 0.0:
        raise ValueError(f"sigma_ref must be > 0. Got {sigma_ref}")
    lo, hi = float(sigma_min), float(sigma_max)
    if lo <= sigma_ref <= hi and noise_to_signal(sigma_ref) == sigma_ref:
        return float(sigma_ref)
    if noise_to_signal(hi) <= sigma_ref:
        return hi
    if noise_to_signal(lo) >= sigma_ref:
        return lo
    lo_log, hi_log = math.log(lo), math.log(hi)
    while hi_log - lo_log > 1e-12:
        mid = 0.5 * (lo_log + hi_log)
        if noise_to_signal(math.exp(mid)) < sigma_ref:
            lo_log = mid
        else:
            hi_log = mid
    return math.exp(0.5 * (lo_log + hi_log))
