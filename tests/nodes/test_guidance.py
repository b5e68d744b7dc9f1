"""The ComfyUI guidance adapter (nodes/_guidance.py) on tiny random-weight models, in-process.

The tiny UNet and a ControlNet of the same shape come from tests/sd_test_models.py; there is
no small CLIP, so CONDITIONING is made directly as ``[[tensor (1, 77, 768), {}]]``.
"""

from __future__ import annotations

import pytest
import torch

from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.render.cameras import canonical_cameras
from flashtex.render.condition import render_light_condition
from flashtex.stage2.config import OptimizeConfig
from flashtex.stage2.context import StepContext
from flashtex.stage2.noise_level import reference_sigma
from flashtex.stage2.sds import SDSConfig, SDSTerm
from flashtex.texture.hashgrid import HashGridConfig, HashGridField


def conds(seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    return [[torch.randn(1, 77, 768, generator=gen), {}]], [[torch.randn(1, 77, 768, generator=gen), {}]]


def guidance(g, tiny, ball, **kw):
    light = EnvironmentLight(studio_environment(32))
    sheet = render_light_condition(ball, canonical_cameras(), light, 64, 64)
    positive, negative = conds()
    control = g.SDSControl(tiny["control_net"], "light")
    positive, negative = g.apply_controlnet(positive, negative, control, sheet, 1.0, (0.0, 1.0))
    return g.ComfyGuidance(tiny["model"], positive, negative, tiny["vae"], 50.0, control, **kw), light


def test_stage1_control_is_replaced_by_the_sds_one(g, tiny, ball):
    guide, _ = guidance(g, tiny, ball)
    stage1 = guide.positive[None][0][1]
    assert len(guide.controls) == 1
    sds_control = guide.controls[0]
    assert stage1["control"] is sds_control and guide.negative[0][1]["control"] is sds_control
    assert sds_control.previous_controlnet is None  # the stage-1 control (sheet hint) is gone


def test_noise_prediction_depends_on_the_control_image(g, tiny, ball):
    guide, _ = guidance(g, tiny, ball)
    gen = torch.Generator().manual_seed(1)
    latents, noise = torch.randn(2, 4, 8, 8, generator=gen), torch.randn(2, 4, 8, 8, generator=gen)
    hint_a = torch.rand(2, 64, 64, 3, generator=gen)
    eps_a = guide.residual(latents, 0.34, noise, hint_a, 1.0, None)
    eps_a2 = guide.residual(latents, 0.34, noise, hint_a, 1.0, None)
    eps_b = guide.residual(latents, 0.34, noise, 1.0 - hint_a, 1.0, None)
    eps_off = guide.residual(latents, 0.34, noise, hint_a, 0.0, None)
    assert eps_a.shape == (2, 4, 8, 8) and torch.isfinite(eps_a).all()
    torch.testing.assert_close(eps_a, eps_a2)  # the hint cache is reset, nothing else changes
    assert (eps_a - eps_b).abs().max() > 1e-4
    assert (eps_a - eps_off).abs().max() > 1e-4


def test_sds_gradient_reaches_the_field_and_follows_the_control_image(g, tiny, ball):
    grads = []
    for mode in ("light", "depth"):
        guide, light = guidance(g, tiny, ball)
        torch.manual_seed(0)
        field = HashGridField(HashGridConfig(levels=4, log2_table_size=10, hidden=16))
        term = SDSTerm(guide, light, SDSConfig(condition_mode=mode, batch_size=2, canonical_every=0))
        ctx = StepContext(60, field, ball, OptimizeConfig(resolution=64), torch.Generator().manual_seed(0))
        term(ctx).backward()
        grad = torch.cat([p.grad.flatten() for p in field.parameters() if p.grad is not None])
        assert torch.isfinite(grad).all() and grad.abs().sum() > 0
        grads.append(grad)
    # Same views, light, noise and t; only the conditioning image (light vs depth) differs.
    assert (grads[0] - grads[1]).abs().max() > 1e-3 * grads[0].abs().max()
    # The encoder is a frozen private copy without the decoder; the VAE itself is untouched.
    assert not any(p.requires_grad for p in guide._encoder.parameters())
    assert guide._encoder.taesd_decoder is None and tiny["vae"].first_stage_model.taesd_decoder is not None
    assert all(p.grad is None for p in tiny["vae"].first_stage_model.parameters())


def test_view_prompts_pick_their_conditioning(g, tiny, ball):
    positive, negative = conds(0)
    other, _ = conds(5)
    guide = g.ComfyGuidance(
        tiny["model"], {"front": positive, "side": other, "back": other}, negative, tiny["vae"], 50.0
    )
    gen = torch.Generator().manual_seed(2)
    latents, noise = torch.randn(2, 4, 8, 8, generator=gen), torch.randn(2, 4, 8, 8, generator=gen)
    both_front = guide.residual(latents, 0.34, noise, None, 1.0, ["front", "front"])
    mixed = guide.residual(latents, 0.34, noise, None, 1.0, ["front", "back"])
    # Batches of 2 and 1 round differently; CFG 50 amplifies that to ~1e-4.
    same = (both_front[0] - mixed[0]).abs().max()
    assert same < 1e-3 and (both_front[1] - mixed[1]).abs().max() > 100 * same


def test_unservable_models_and_vaes_are_refused_by_name(g, tiny):
    import comfy.latent_formats

    positive, negative = conds()
    with pytest.raises(ValueError, match="cannot encode"):
        g.ComfyGuidance(tiny["model"], positive, negative, None, 50.0)
    audio = tiny["model"].clone()
    audio.add_object_patch("latent_format", comfy.latent_formats.StableAudio1())
    with pytest.raises(ValueError, match=r"\(SD15\) works on 1-D StableAudio1 latents"):
        g.ComfyGuidance(audio, positive, negative, tiny["vae"], 50.0)
    sd3_latents = tiny["model"].clone()
    sd3_latents.add_object_patch("latent_format", comfy.latent_formats.SD3())
    with pytest.raises(ValueError, match="4-channel 2-D latents but the model \\(SD15\\) takes 16-channel"):
        g.ComfyGuidance(sd3_latents, positive, negative, tiny["vae"], 50.0)


def test_model_patches_are_honoured(g, tiny):
    """A model's sampler CFG patch (what RescaleCFG installs) is used: one that halves the scale makes
    CFG 50 equal plain CFG 25."""
    positive, negative = conds()
    halved = tiny["model"].clone()
    halved.set_model_sampler_cfg_function(
        lambda a: a["uncond"] + 0.5 * a["cond_scale"] * (a["cond"] - a["uncond"])
    )
    gen = torch.Generator().manual_seed(3)
    latents, noise = torch.randn(1, 4, 8, 8, generator=gen), torch.randn(1, 4, 8, 8, generator=gen)
    patched = g.ComfyGuidance(halved, positive, negative, tiny["vae"], 50.0)
    plain_25 = g.ComfyGuidance(tiny["model"], positive, negative, tiny["vae"], 25.0)
    plain_50 = g.ComfyGuidance(tiny["model"], positive, negative, tiny["vae"], 50.0)
    eps_patched = patched.residual(latents, 0.34, noise, None, 1.0, None)
    torch.testing.assert_close(eps_patched, plain_25.residual(latents, 0.34, noise, None, 1.0, None))
    assert (eps_patched - plain_50.residual(latents, 0.34, noise, None, 1.0, None)).abs().max() > 1e-3


def test_seeded_sds_run_is_deterministic_on_cpu(g, tiny, ball):
    from flashtex.stage2.loop import optimize_field
    from flashtex.stage2.schedule import Schedule

    results = []
    for _ in range(2):
        guide, light = guidance(g, tiny, ball)
        torch.manual_seed(0)
        field = HashGridField(HashGridConfig(levels=4, log2_table_size=10, hidden=16))
        term = SDSTerm(guide, light, SDSConfig(batch_size=2))
        config = OptimizeConfig(iterations=3, resolution=64, seed=11)
        out = optimize_field(field, ball, [term], config, Schedule(warmup=0, alternate=True))
        assert [list(r) for r in out.losses] == [["sds"], [], ["sds"]]  # odd steps: recon (none here)
        results.append(torch.cat([p.detach().flatten() for p in out.field.parameters()]))
    torch.testing.assert_close(results[0], results[1], rtol=0, atol=0)


def test_noise_prediction_equals_cfg_of_the_models_own_outputs(g, tiny, ball):
    """Known values: residual = eps_u + cfg (eps_c - eps_u) - eps with eps_* = (x_t - x0_*) / sigma, where
    x0_* is the model's own denoised output (``apply_model``) at x_t = z + sigma eps, z the model-space
    latent, and sigma the model's at t (SD1.5's schedule is the reference)."""
    positive, negative = conds()
    guide = g.ComfyGuidance(tiny["model"], positive, negative, tiny["vae"], 50.0)
    gen = torch.Generator().manual_seed(4)
    latents, noise = torch.randn(2, 4, 8, 8, generator=gen), torch.randn(2, 4, 8, 8, generator=gen)
    t = 0.07
    sigma = guide.sampling.percent_to_sigma(1.0 - t)
    ours = guide.residual(latents, reference_sigma(t), noise, None, 1.0, None)
    x_t = latents + sigma * noise
    sigmas = torch.full((2,), sigma)
    with torch.no_grad():
        eps = [
            (x_t - tiny["model"].model.apply_model(x_t, sigmas, c_crossattn=c[0][0].expand(2, -1, -1)))
            / sigma
            for c in (positive, negative)
        ]
    torch.testing.assert_close(ours, eps[1] + 50.0 * (eps[0] - eps[1]) - noise, rtol=1e-3, atol=1e-3)


def test_inputs_are_not_mutated(g, tiny, ball):
    guide, light = guidance(g, tiny, ball)
    stage1 = guide.controls[0].previous_controlnet  # None: stripped; the originals stay as they were
    positive, negative = conds()
    control = g.SDSControl(tiny["control_net"], "light")
    sheet = torch.rand(4, 64, 64, 3)
    pos, neg = g.apply_controlnet(positive, negative, control, sheet, 0.8, (0.1, 0.9))
    before = (pos[0][1]["control"].cond_hint_original.clone(), pos[0][1]["control"].strength)
    guide = g.ComfyGuidance(tiny["model"], pos, neg, tiny["vae"], 50.0, control)
    guide.residual(
        torch.randn(1, 4, 8, 8), 0.34, torch.randn(1, 4, 8, 8), torch.rand(1, 64, 64, 3), 0.3, None
    )
    after = pos[0][1]["control"]
    assert stage1 is None and after.strength == before[1] and after.timestep_percent_range == (0.1, 0.9)
    torch.testing.assert_close(after.cond_hint_original, before[0])
    assert "control" not in positive[0][1]  # apply_controlnet copied the dicts


def test_view_prompts_inherit_what_was_set_after_encoding(g):
    """FluxGuidance (or an SDXL size node) sets options on the prompt's conditioning after FlashTex
    TextEncode put the view prompts in it: each view's conditioning gets them, its own encoding stays."""
    gen = torch.Generator().manual_seed(0)
    views = {n: [[torch.randn(1, 77, 768, generator=gen), {"pooled_output": torch.full((1, 4), i)}]]
             for i, n in enumerate(("front", "side", "back"))}  # fmt: skip
    positive = [
        [torch.randn(1, 77, 768), {g.VIEW_PROMPTS_KEY: views, "guidance": 7.0, "pooled_output": None}]
    ]
    got = g.view_conditionings(positive)
    for i, name in enumerate(("front", "side", "back")):
        opts = got[name][0][1]
        assert opts["guidance"] == 7.0 and g.VIEW_PROMPTS_KEY not in opts
        assert float(opts["pooled_output"][0, 0]) == i  # the view's own encoding, not the prompt's
    assert "guidance" not in views["front"][0][1]  # the cached conditioning is not changed
