"""The one place that touches ComfyUI's sampler and ControlNet internals: SDS guidance from a
MODEL, CONDITIONING, VAE and an optional ControlNet (the :class:`flashtex.stage2.sds.Guidance` protocol).

Predictions go through ``comfy.samplers.CFGGuider`` with a one-call ``KSAMPLER``: the guider
loads the models through ComfyUI's model management (so ``--lowvram``/``--cpu`` apply), applies
the model's patches (RescaleCFG, LoRAs and the like), the ControlNet attached to the conditioning
and what the conditioning carries (Flux's embedded guidance, SDXL's size conditioning), and
cleans up after each call. The sampler function sees the model-space latent noised by the
model's own ``noise_scaling`` and gets the guided denoised ``x0`` back from the model's own
``calculate_denoised``.

Everything family-specific comes from the model's ``model_sampling`` and ``latent_format``, so
one formulation serves EPS (SD1.x, SDXL), V_PREDICTION (SD2.x-v), EDM, X0, IMG_TO_IMG, CONST
(the rectified flows of SD3, Flux, Flux.2, Z-Image, Qwen-Image) and COSMOS_RFLOW: the model's
sigma is the one whose noise scaling has the reference signal-to-noise ratio
(:func:`flashtex.stage2.noise_level.sigma_matching`), and the residual is
``(z - x0) / sigma_ref`` (:class:`flashtex.stage2.sds.Guidance`). Families whose latents are
not images (audio, 3D shapes) or whose VAE does not match the model are refused before any work.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import comfy.model_management
import comfy.samplers
import torch

from ..flashtex.stage2.noise_level import sigma_matching

# Where FlashTex TextEncode keeps the encodings of the per-view prompts in the conditioning's
# options; ComfyUI's samplers and conditioning nodes carry unknown keys along untouched.
VIEW_PROMPTS_KEY = "flashtex_view_prompts"
# Parts of a VAE model that encoding does not use (SD's AutoencoderKL, TAESD), left out of the copy.
DECODER_PARTS = ("decoder", "post_quant_conv", "taesd_decoder")


@dataclass
class SDSControl:
    """What LightControlNetApply hands SDSOptimize: the ControlNet, what its image shows
    (:data:`flashtex.render.condition.CONDITION_MODES`) and the control objects it attached to the stage-1
    conditioning (SDSOptimize replaces those with its own, re-rendered every step)."""

    control_net: object
    mode: str
    vae: object | None = None
    applied: list = field(default_factory=list)


def _kept(control, applied: list) -> list:
    """The controls of a conditioning's ControlNet chain that are not in ``applied``, top first."""
    chain = []
    while control is not None:
        if not any(control is a for a in applied):
            chain.append(control)
        control = control.previous_controlnet
    return chain


def _rebuilt(chain: list):
    """Copies of ``chain`` (top first) linked in the same order; None for an empty chain."""
    prev = None
    for c in reversed(chain):
        prev = c.copy().set_previous_controlnet(prev)
    return prev


def apply_controlnet(
    positive: list,
    negative: list,
    control: SDSControl,
    image: torch.Tensor,
    strength: float,
    percent_range: tuple[float, float],
) -> tuple[list, list]:
    """Attach ``control.control_net`` showing ``image`` ((B, H, W, 3) in [0, 1]) to copies of both
    conditionings, as ComfyUI's Apply ControlNet (Advanced) does: one control object per previous
    chain, shared by positive and negative. Records the attached objects in ``control.applied``."""
    hint = image.movedim(-1, 1)
    made: dict[int, object] = {}
    out = []
    for conditioning in (positive, negative):
        cond = []
        for emb, opts in conditioning:
            d = opts.copy()
            prev = d.get("control")
            if strength > 0:
                if id(prev) not in made:
                    c = control.control_net.copy().set_cond_hint(
                        hint, strength, percent_range, vae=control.vae
                    )
                    made[id(prev)] = c.set_previous_controlnet(prev)
                d["control"] = made[id(prev)]
                d["control_apply_to_uncond"] = False
            cond.append([emb, d])
        out.append(cond)
    control.applied = list(made.values())
    return out[0], out[1]


def encode_view_prompts(clip, view_texts: dict[str, str]) -> dict[str, list]:
    """CONDITIONING per SDS view name, from each view's prompt text
    (:func:`flashtex.stage2.sds.view_prompts`: the prompt with ", back view" appended, ...)."""
    return {name: clip.encode_from_tokens_scheduled(clip.tokenize(text)) for name, text in view_texts.items()}


def encode_prompt(clip, prompt: str, view_texts: dict[str, str]) -> list:
    """CLIPTextEncode's CONDITIONING of ``prompt``, carrying the encodings of its per-view prompts
    for SDS, so the prompt is typed once (:func:`view_conditionings` reads them back, downstream
    of any ControlNet applied to it)."""
    views = encode_view_prompts(clip, view_texts)
    return [
        [emb, {**opts, VIEW_PROMPTS_KEY: views}]
        for emb, opts in clip.encode_from_tokens_scheduled(clip.tokenize(prompt))
    ]


def view_conditionings(positive: list) -> dict[str, list] | None:
    """The per-view CONDITIONING that :func:`encode_prompt` put in ``positive``, or None.

    Options set on ``positive`` after the encoding (Flux's ``guidance`` from FluxGuidance, SDXL's
    sizes from a conditioning node) are carried over to each view's conditioning where it lacks
    them; its own encoding (``pooled_output``, an attention mask) stays."""
    for _, opts in positive:
        if VIEW_PROMPTS_KEY in opts:
            shared = {k: v for k, v in opts.items() if k not in (VIEW_PROMPTS_KEY, "control")}
            return {
                name: [[emb, {**shared, **view_opts}] for emb, view_opts in cond]
                for name, cond in opts[VIEW_PROMPTS_KEY].items()
            }
    return None


def family_name(model) -> str:
    """The model's family as ComfyUI detected it (``"SDXL"``, ``"Flux"``, ``"ZImage"``, ...)."""
    config = getattr(model.model, "model_config", None)
    return type(config).__name__ if config is not None else type(model.model).__name__


def check_servable(model, vae) -> None:
    """Raise ``ValueError`` naming the family and what is missing when SDS cannot use ``model``
    with ``vae``: latents that are not images (audio, 3D shapes), a sampling object without
    ComfyUI's noise scaling, or a VAE that cannot encode or makes other latents."""
    name = family_name(model)
    sampling = model.get_model_object("model_sampling")
    latent_format = model.get_model_object("latent_format")
    missing = [
        m
        for m in ("noise_scaling", "calculate_denoised", "sigma_min", "sigma_max")
        if not hasattr(sampling, m)
    ]
    if missing:
        raise ValueError(
            f"the model ({name}) samples with {type(sampling).__name__}, which has no {', '.join(missing)}; "
            "SDS needs ComfyUI's noise scaling and denoised prediction"
        )
    dims = getattr(latent_format, "latent_dimensions", 2)
    if dims not in (2, 3):
        raise ValueError(
            f"the model ({name}) works on {dims}-D {type(latent_format).__name__} latents (not images), "
            "so it cannot judge renders; use an image model (SD1.5, SDXL, SD3, Flux, Z-Image, Qwen-Image)"
        )
    if vae is None or not hasattr(vae.first_stage_model, "encode"):
        raise ValueError("the VAE cannot encode images; connect the checkpoint's VAE or TAESD (vae_approx)")
    vae_dims = getattr(vae, "latent_dim", 2)
    if vae_dims != dims or vae.latent_channels != latent_format.latent_channels:
        raise ValueError(
            f"the VAE makes {vae.latent_channels}-channel {vae_dims}-D latents but the model ({name}) takes "
            f"{latent_format.latent_channels}-channel {dims}-D {type(latent_format).__name__} latents; "
            "use the VAE (or the tiny TAESD) of the model's family"
        )


class ComfyGuidance:
    """SDS guidance through ComfyUI, for any image model family.

    Args:
        model: a ComfyUI MODEL (ModelPatcher). vae: a VAE of the model's family that can encode
            (the checkpoint's VAE or TAESD / taesdxl / taesd3 / taef1).
        positive: CONDITIONING, or a dict view name -> CONDITIONING (``"front"``, ``"side"``,
            ``"back"``) for view-dependent prompts. negative: CONDITIONING.
        cfg: classifier-free guidance scale (50 in FlashTex; 1 for guidance-distilled models such
            as Flux dev, whose guidance rides in the conditioning: core FluxGuidance).
        control: the :class:`SDSControl` of LightControlNetApply, or None. Its stage-1 strength and
            start/end range do not apply here: SDS anneals the strength itself over the whole run.

    Raises:
        ValueError: :func:`check_servable`.
    """

    def __init__(self, model, positive, negative, vae, cfg: float, control: SDSControl | None = None):
        check_servable(model, vae)
        self.model = model
        self.vae = vae
        self.cfg = float(cfg)
        self.sampling = model.get_model_object("model_sampling")
        self.latent_format = model.get_model_object("latent_format")
        self.controls: list = []
        self._encoder = None
        memo: dict[int, object] = {}
        positives = positive if isinstance(positive, dict) else {None: positive}
        self.positive = {k: self._attach(v, control, memo) for k, v in positives.items()}
        self.negative = self._attach(negative, control, memo)

    def _attach(self, conditioning, control: SDSControl | None, memo: dict) -> list:
        if control is None:
            return conditioning
        out = []
        for emb, opts in conditioning:
            d = opts.copy()
            kept = _kept(d.get("control"), control.applied)
            # One SDS control per remaining chain, shared by positive and negative, so ComfyUI can
            # batch cond and uncond into one UNet call.
            key = tuple(id(c) for c in kept)
            if key not in memo:
                c = control.control_net.copy().set_cond_hint(
                    torch.zeros(1, 3, 8, 8), 1.0, (0.0, 1.0), vae=control.vae
                )
                c.set_previous_controlnet(_rebuilt(kept))
                memo[key] = c
                self.controls.append(c)
            d["control"] = memo[key]
            d["control_apply_to_uncond"] = False
            out.append([emb, d])
        return out

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        vae = self.vae
        if self._encoder is None:
            comfy.model_management.load_models_gpu([vae.patcher])
            # ComfyUI loads weights inside inference mode, and autograd cannot save inference tensors
            # for the backward pass: train through a private copy of the encoding half, frozen.
            # Image VAEs encode without their decoder, so the copy leaves it out; a video VAE's
            # encoder resets the decoder's frame cache too (Wan's), so it is copied whole.
            model = vae.first_stage_model
            parts = DECODER_PARTS if getattr(vae, "latent_dim", 2) == 2 else ()
            skip = {id(getattr(model, n)): None for n in parts if getattr(model, n, None) is not None}
            self._encoder = copy.deepcopy(model, memo=skip).requires_grad_(False)
        x = vae.process_input(images.movedim(-1, 1)).to(vae.device, vae.vae_dtype)
        if getattr(vae, "latent_dim", 2) == 3:
            x = x.unsqueeze(2)  # a video VAE (Qwen-Image's Wan VAE): each view is a 1-frame clip
        return self.latent_format.process_in(self._encoder.encode(x).float())

    def noise_to_signal(self, sigma: float) -> float:
        """The ratio of the noise to the signal coefficient in the model's ``noise_scaling`` at
        its own ``sigma`` (EPS: sigma; a rectified flow: s / (1 - s)); inf without signal."""
        s = torch.tensor(float(sigma), dtype=torch.float64)
        one, zero = torch.ones(1, dtype=torch.float64), torch.zeros(1, dtype=torch.float64)
        signal = float(self.sampling.noise_scaling(s, zero.clone(), one.clone()))
        noise = float(self.sampling.noise_scaling(s, one.clone(), zero.clone()))
        return noise / signal if signal > 0 else float("inf")

    def model_sigma(self, sigma_ref: float) -> float:
        """The model's sigma with the signal-to-noise ratio of the reference sigma."""
        lo, hi = float(self.sampling.sigma_min), float(self.sampling.sigma_max)
        return sigma_matching(self.noise_to_signal, sigma_ref, lo, hi)

    def residual(self, latents, sigma, noise, control_image, control_strength, view_names):
        model_sigma = self.model_sigma(sigma)
        out = torch.empty_like(latents, dtype=torch.float32)
        groups: dict = {}
        for i, name in enumerate(view_names or [None] * latents.shape[0]):
            groups.setdefault(name if name in self.positive else None, []).append(i)
        for name, index in groups.items():
            idx = torch.tensor(index, device=latents.device)
            hint = (
                None if control_image is None else control_image[idx.to(control_image.device)].movedim(-1, 1)
            )
            x0 = self._denoise(
                latents[idx], model_sigma, noise[idx], self.positive[name], hint, control_strength
            )
            out[idx] = (latents[idx].float() - x0) / sigma
        return out

    def _denoise(self, latents, sigma, noise, positive, hint, strength) -> torch.Tensor:
        """The guided x0 of ``latents`` noised with ``noise`` at the model's ``sigma``."""
        for c in self.controls:
            if hint is not None:
                c.cond_hint_original = hint.float()
            c.cond_hint = None  # ComfyUI caches the resized hint until the shape changes
            c.strength = float(strength)
        out: dict[str, torch.Tensor] = {}

        def one_call(model, x, sigmas, extra_args=None, callback=None, disable=None):
            out["x0"] = model(x, sigmas[0] * x.new_ones(x.shape[0]), **(extra_args or {}))
            return out["x0"]

        guider = comfy.samplers.CFGGuider(self.model)
        guider.set_conds(positive, self.negative)
        guider.set_cfg(self.cfg)
        sigmas = torch.tensor([sigma, 0.0])
        # The guider takes VAE-space latents and applies the model's latent scaling itself. It runs
        # in inference mode, as ComfyUI's samplers do: ControlNets update their weights in place on
        # their first call (SD3.5's copies the model's patch embedding), and those are inference
        # tensors. The clone makes the prediction an ordinary tensor again.
        with torch.inference_mode():
            guider.sample(
                noise,
                self.latent_format.process_out(latents),
                comfy.samplers.KSAMPLER(one_call),
                sigmas,
                disable_pbar=True,
                seed=0,
            )
        return out["x0"].float().to(latents.device).clone()
