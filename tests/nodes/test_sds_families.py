"""SDS on every sampling type ComfyUI defines, through the real adapter (nodes/_guidance.py), in-process.

* On SD1.5 the general formulation gives the gradient of the eps path it replaced (seeded, with a
  ControlNet and CFG 50), the eps prediction computed independently by ``sd_test_models.predict_eps``.
* A stand-in network with a known denoised prediction (tests/target_denoiser.py) shows, for each
  sampling type, that the residual is the denoiser's error at the reference noise level, and that
  SDS drives a texture's latents towards the prediction. Planted defects (a flipped sign, the
  model's sigma taken unconverted, its timestep taken for its sigma) must fail those checks.
"""

from __future__ import annotations

import pytest
import torch
from target_denoiser import SAMPLING_TYPES, TargetDenoiser, posterior_mean, sampling_object

from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.render.cameras import canonical_cameras
from flashtex.render.condition import render_light_condition
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.context import StepContext
from flashtex.stage2.loop import optimize_field
from flashtex.stage2.noise_level import alpha_bar, reference_sigma
from flashtex.stage2.schedule import Schedule
from flashtex.stage2.sds import SDSConfig, SDSTerm, sds_weight
from flashtex.texture.hashgrid import HashGridConfig, HashGridField

RES = 64  # renders of 64^2: 8x8 latents


def conds(seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    return [[torch.randn(1, 77, 768, generator=gen), {}]], [[torch.randn(1, 77, 768, generator=gen), {}]]


def test_sd15_gradient_equals_the_eps_path(g, tiny, ball):
    """The eps path: x_t = z + sigma eps at the model's own sigma for t, gradient w(t) (eps_pred - eps).
    The general one: the residual at the reference sigma, times w of the reference's abar."""
    import sd_test_models

    light = EnvironmentLight(studio_environment(32))
    hint = render_light_condition(ball, canonical_cameras()[:2], light, RES, RES)
    positive, negative = conds()
    control = g.SDSControl(tiny["control_net"], "light")
    pos, neg = g.apply_controlnet(positive, negative, control, hint, 1.0, (0.0, 1.0))
    guide = g.ComfyGuidance(tiny["model"], pos, neg, tiny["vae"], 50.0, control)
    gen = torch.Generator().manual_seed(7)
    latents, noise = torch.randn(2, 4, 8, 8, generator=gen), torch.randn(2, 4, 8, 8, generator=gen)
    for t in (0.1, 0.02):
        sigma = guide.sampling.percent_to_sigma(1.0 - t)
        eps = sd_test_models.predict_eps(
            tiny["model"], latents + sigma * noise, sigma, positive[0][0], tiny["control_net"], hint,
            0.5, negative[0][0], cfg=50.0,
        )  # fmt: skip
        old = sds_weight(1.0 / (1.0 + sigma**2)) * (eps - noise)
        ref = reference_sigma(t)
        new = sds_weight(alpha_bar(ref)) * guide.residual(latents, ref, noise, hint, 0.5, None)
        assert old.abs().max() > 1e-2
        torch.testing.assert_close(new, old, rtol=1e-4, atol=1e-4 * float(old.abs().max()))


def target_model(tiny, kind: str, target: torch.Tensor, spread: float = 0.0):
    """The tiny SD1.5 model with the ``kind`` sampling object and a :class:`TargetDenoiser` network."""
    model = tiny["model"].clone()
    sampling = sampling_object(kind, model.model.model_config)
    model.add_object_patch("model_sampling", sampling)
    net = TargetDenoiser(sampling, target, spread)
    model.add_object_patch("diffusion_model", net)
    return model, net


def expected_residual(guide, latents, sigma_ref, noise, target, spread):
    """The residual a correct guidance returns: (z - E[z | z + sigma_ref eps]) / sigma_ref."""
    x_ref = latents + sigma_ref * noise
    return (latents - posterior_mean(target, x_ref, torch.tensor(sigma_ref), spread)) / sigma_ref


def residual_error(g_cls, tiny, kind: str, sigma_ref: float = reference_sigma(0.1)) -> float:
    gen = torch.Generator().manual_seed(3)
    latents, noise = torch.randn(2, 4, 8, 8, generator=gen), torch.randn(2, 4, 8, 8, generator=gen)
    target = torch.randn(2, 4, 8, 8, generator=gen)
    model, _ = target_model(tiny, kind, target, spread=0.7)
    positive, negative = conds()
    guide = g_cls(model, positive, negative, tiny["vae"], 7.0)
    ours = guide.residual(latents, sigma_ref, noise, None, 1.0, None)
    want = expected_residual(guide, latents, sigma_ref, noise, target, 0.7)
    error = float((ours - want).abs().max() / want.abs().max())
    return error if torch.isfinite(ours).all() else float("inf")


@pytest.mark.parametrize("kind", SAMPLING_TYPES)
def test_residual_is_the_denoisers_error_at_the_reference_noise(g, tiny, kind):
    for t in (0.1, 0.02, 0.5):
        assert residual_error(g.ComfyGuidance, tiny, kind, reference_sigma(t)) < 1e-4, t


def planted(g):
    """Guidances with one defect each."""

    class FlippedSign(g.ComfyGuidance):
        def residual(self, *args):
            return -super().residual(*args)

    class SigmaUnconverted(g.ComfyGuidance):
        def model_sigma(self, sigma_ref):
            return sigma_ref

    class TimestepForSigma(g.ComfyGuidance):
        def model_sigma(self, sigma_ref):
            sigma = torch.tensor(super().model_sigma(sigma_ref))
            return min(float(self.sampling.timestep(sigma)), float(self.sampling.sigma_max))

    return FlippedSign, SigmaUnconverted, TimestepForSigma


@pytest.mark.parametrize("kind", ["sd3", "flux", "edm"])
def test_planted_defects_fail_the_residual_check(g, tiny, kind):
    flipped, unconverted, timestep = planted(g)
    # Flux's timestep is its sigma, and EDM's sigma is the reference's: those mix-ups change nothing.
    defects = {
        "sd3": [flipped, unconverted, timestep],
        "flux": [flipped, unconverted],
        "edm": [flipped, timestep],
    }
    for defect in defects[kind]:
        assert residual_error(defect, tiny, kind) > 0.05, defect.__name__


def latent_distance(term: SDSTerm, guide, field, mesh, target) -> float:
    ctx = StepContext(0, field, mesh, OptimizeConfig(resolution=RES), torch.Generator().manual_seed(0))
    with torch.no_grad():
        image, _ = term.render(ctx, canonical_cameras(), term.light)
        return float((guide.encode(image) - target).pow(2).mean().sqrt())


def pull(g_cls, tiny, ball, kind: str, steps: int = 12) -> tuple[float, float]:
    """Latent RMS distance to the target at the canonical views before and after ``steps`` SDS steps
    with a denoiser that predicts the target (the latents of a red, green and blue ball)."""
    light = EnvironmentLight(studio_environment(32))
    torch.manual_seed(0)
    start = HashGridField(HashGridConfig(levels=4, log2_table_size=10, hidden=16))
    config = SDSConfig(condition_mode=None, shading="albedo", canonical_every=1, grad_clip=0.0)
    colours = torch.tensor([[0.8, 0.1, 0.1], [0.1, 0.7, 0.2], [0.1, 0.2, 0.8], [0.7, 0.7, 0.1]])
    painted = ball_views(ball, colours)
    probe = g_cls(tiny["model"], *conds(), tiny["vae"], 1.0)
    target = probe.encode(painted)
    model, net = target_model(tiny, kind, target)
    guide = g_cls(model, *conds(), tiny["vae"], 7.0)
    term = SDSTerm(guide, light, config)
    before = latent_distance(term, guide, start, ball, target)
    run = OptimizeConfig(iterations=2 * steps, resolution=RES, seed=1, lr=0.03)
    out = optimize_field(start, ball, [term], run, Schedule(warmup=0, alternate=True))
    assert len(net.calls) >= steps
    return before, latent_distance(term, guide, out.field, ball, target)


def ball_views(ball, colours: torch.Tensor) -> torch.Tensor:
    """The ball at the canonical views, one flat colour each, on black: (4, RES, RES, 3)."""
    from flashtex.render.gbuffer import surface

    surf = surface(ball, canonical_cameras(), RES, RES)
    return surf.mask[..., None].float() * colours[:, None, None, :]


@pytest.mark.parametrize("kind", SAMPLING_TYPES)
def test_sds_drives_the_texture_towards_the_prediction(g, tiny, ball, kind):
    before, after = pull(g.ComfyGuidance, tiny, ball, kind)
    assert after < 0.6 * before, (before, after)


def test_a_flipped_sign_drives_the_texture_away(g, tiny, ball):
    flipped = planted(g)[0]
    before, after = pull(flipped, tiny, ball, "flux", steps=6)
    assert after > before, (before, after)


def test_qwen_image_with_its_video_vae_is_served(g, ball):
    """Qwen-Image's Wan VAE makes 5-D latents (B, 16, 1, h, w): each view is encoded as a 1-frame clip,
    the flow model denoises it, and the SDS gradient reaches the texture."""
    import comfy.sd
    import family_test_models as fam

    model = comfy.sd.load_diffusion_model_state_dict(fam.qwen_image_state_dict())
    vae = comfy.sd.VAE(sd=fam.wan21_vae_state_dict())
    assert type(model.model.model_config).__name__ == "QwenImage" and vae.latent_dim == 3
    gen = torch.Generator().manual_seed(0)
    positive = [[torch.randn(1, 12, fam.QWEN_IMAGE_CONTEXT, generator=gen), {}]]
    negative = [[torch.zeros(1, 12, fam.QWEN_IMAGE_CONTEXT), {}]]
    guide = g.ComfyGuidance(model, positive, negative, vae, 4.0)
    light = EnvironmentLight(studio_environment(32))
    torch.manual_seed(0)
    field = HashGridField(HashGridConfig(levels=4, log2_table_size=10, hidden=16))
    term = SDSTerm(guide, light, SDSConfig(condition_mode=None, batch_size=2, canonical_every=0))
    ctx = StepContext(60, field, ball, OptimizeConfig(resolution=RES), torch.Generator().manual_seed(0))
    term(ctx).backward()
    latents = guide.encode(term.last_render)
    assert latents.shape == (2, 16, 1, RES // 8, RES // 8)
    grad = torch.cat([p.grad.flatten() for p in field.parameters() if p.grad is not None])
    assert torch.isfinite(grad).all() and grad.abs().sum() > 0
