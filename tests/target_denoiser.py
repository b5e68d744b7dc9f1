"""A stand-in diffusion model with a known answer, for checking SDS on every ComfyUI sampling type.

:class:`TargetDenoiser` takes the place of a model's network (``add_object_patch("diffusion_model",
...)``). Whatever the sampling type, ComfyUI's ``calculate_denoised`` of its raw output is the
posterior mean of latents drawn from N(target, spread^2 I):

    x0 = target + spread^2 / (spread^2 + r^2) (x_t / a - target)

where ``a`` and ``b`` are the signal and noise coefficients of the model's ``noise_scaling`` at the
sigma it is called with and ``r = b / a`` (spread 0: x0 is the target itself). The raw output is
found by inverting the model's own ``calculate_input`` and ``calculate_denoised`` (both affine in
their tensor argument), so the check goes through everything ComfyUI does in a sampling step.

:func:`sampling_object` builds each sampling type the way ComfyUI's core ModelSampling* nodes
(``comfy_extras/nodes_model_advanced.py``) do, from ComfyUI's own classes, on the model's config.
"""

from __future__ import annotations

import torch
from sd_test_models import comfy_importable

SAMPLING_TYPES = ("eps", "v_prediction", "x0", "img_to_img", "lcm", "sd3", "flux", "edm", "cosmos_rflow")


def sampling_object(kind: str, model_config):
    """A ``model_sampling`` object of ``kind`` (:data:`SAMPLING_TYPES`), as the core nodes make it:
    ModelSamplingDiscrete (eps, v_prediction, x0, img_to_img, lcm), ModelSamplingSD3 (shift 3),
    ModelSamplingFlux (1024^2: shift 1.15 / 0.5) and ModelSamplingContinuousEDM (edm, cosmos_rflow)."""
    comfy_importable()
    import comfy.model_sampling as ms

    discrete = {"eps": ms.EPS, "v_prediction": ms.V_PREDICTION, "x0": ms.X0, "img_to_img": ms.IMG_TO_IMG}
    if kind in discrete or kind == "lcm":
        if kind == "lcm":
            base, pred = _lcm_classes()
        else:
            base, pred = ms.ModelSamplingDiscrete, discrete[kind]
        return type("ModelSamplingAdvanced", (base, pred), {})(model_config)
    if kind == "sd3":
        s = type("ModelSamplingAdvanced", (ms.ModelSamplingDiscreteFlow, ms.CONST), {})(model_config)
        s.set_parameters(shift=3.0, multiplier=1000)
        return s
    if kind == "flux":
        s = type("ModelSamplingAdvanced", (ms.ModelSamplingFlux, ms.CONST), {})(model_config)
        mm = (1.15 - 0.5) / (4096 - 256)
        s.set_parameters(shift=(1024 * 1024 / 256) * mm + (0.5 - mm * 256))  # ModelSamplingFlux at 1024^2
        return s
    if kind == "edm":
        s = type("ModelSamplingAdvanced", (ms.ModelSamplingContinuousEDM, ms.EDM), {})(model_config)
        s.set_parameters(0.002, 120.0, 0.5)  # sigma_min, sigma_max, sigma_data
        return s
    if kind == "cosmos_rflow":
        s = type("ModelSamplingAdvanced", (ms.ModelSamplingCosmosRFlow, ms.COSMOS_RFLOW), {})(model_config)
        s.set_parameters(0.002, 120.0, 1.0)
        return s
    raise ValueError(f"unknown sampling type {kind!r}; one of {SAMPLING_TYPES}")


def _lcm_classes():
    import comfy.model_sampling as ms

    class LCM(ms.EPS):  # the core node's LCM (comfy_extras.nodes_model_advanced.LCM), which imports nodes.py
        def calculate_denoised(self, sigma, model_output, model_input):
            timestep = self.timestep(sigma).view(sigma.shape[:1] + (1,) * (model_output.ndim - 1))
            sigma = sigma.view(sigma.shape[:1] + (1,) * (model_output.ndim - 1))
            x0 = model_input - model_output * sigma
            scaled = timestep * 10.0
            c_skip = 0.25 / (scaled**2 + 0.25)
            c_out = scaled / (scaled**2 + 0.25) ** 0.5
            return c_out * x0 + c_skip * model_input

    return ms.ModelSamplingDiscrete, LCM


def coefficients(sampling, sigma: torch.Tensor, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Signal and noise coefficients (a, b) of ``sampling.noise_scaling`` at ``sigma`` ((B,)),
    shaped to broadcast against ``like`` (B, ...)."""
    ones, zeros = torch.ones_like(like), torch.zeros_like(like)
    return sampling.noise_scaling(sigma, zeros, ones.clone()), sampling.noise_scaling(
        sigma, ones, zeros.clone()
    )


def posterior_mean(target: torch.Tensor, x_ref: torch.Tensor, r: torch.Tensor, spread: float) -> torch.Tensor:
    """E[z | z + r eps = x_ref] for z ~ N(target, spread^2 I)."""
    if spread == 0:
        return target.expand_as(x_ref)
    k = spread**2 / (spread**2 + r**2)
    return target + k * (x_ref - target)


class TargetDenoiser(torch.nn.Module):
    """The network of a model whose denoised prediction is :func:`posterior_mean` of ``target``
    ((B, C, h, w) model-space latents, one per batch row; a (1, ...) target serves any batch).

    Args:
        sampling: the model's ``model_sampling`` (what ComfyUI converts with).
        target: the latents the prediction pulls towards.
        spread: the prior's standard deviation (0: the prediction is ``target``).
    """

    def __init__(self, sampling, target: torch.Tensor, spread: float = 0.0) -> None:
        super().__init__()
        self.sampling = sampling
        self.register_buffer("target", target.float().clone())
        self.spread = float(spread)
        self.dtype = torch.float32  # what ComfyUI's BaseModel reads off its network
        self.calls: list[float] = []

    def forward(self, xc, timesteps, context=None, transformer_options=None, **kwargs):
        sigma = transformer_options["sigmas"].float()  # the call's sigmas; cond and uncond share them
        sigma = sigma.repeat(xc.shape[0] // sigma.shape[0])
        self.calls.append(float(sigma[0]))
        ones = torch.ones_like(xc)
        x_t = xc / self.sampling.calculate_input(sigma, ones)
        a, b = coefficients(self.sampling, sigma, x_t)
        target = self.target.to(xc)
        if target.shape[0] != x_t.shape[0]:  # cond and uncond rows batched together: B rows each
            target = target.repeat(x_t.shape[0] // target.shape[0], *([1] * (target.ndim - 1)))
        x0 = posterior_mean(target, x_t / a, b / a, self.spread)
        zero = self.sampling.calculate_denoised(sigma, torch.zeros_like(x_t), x_t)
        slope = self.sampling.calculate_denoised(sigma, ones, x_t) - zero
        return (x0 - zero) / slope
