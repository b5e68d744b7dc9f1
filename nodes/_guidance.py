"""The one place that touches ComfyUI's sampler and ControlNet internals: SDS guidance from a
MODEL, CONDITIONING, VAE and an optional ControlNet (the :class:`flashtex.stage2.sds.Guidance` protocol).

Noise predictions go through ``comfy.samplers.CFGGuider`` with a one-call ``KSAMPLER``: the
guider loads the models through ComfyUI's model management (so ``--lowvram``/``--cpu`` apply),
applies the model's patches (RescaleCFG and the like) and the ControlNet attached to the
conditioning, and cleans up after each call. The sampler function sees the model-space latent
noised by the model's own ``noise_scaling`` and gets the CFG-combined x0 back; the noise
prediction is (x_t - x0) / sigma, which holds for every model whose sampling object is EPS or
V_PREDICTION (SD1.x, SD2.x-v, SDXL). Flow models (SD3, Flux) are refused.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import comfy.latent_formats
import comfy.model_management
import comfy.model_sampling
import comfy.samplers
import torch

SUPPORTED_LATENTS = (comfy.latent_formats.SD15, comfy.latent_formats.SDXL)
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
    """The per-view CONDITIONING that :func:`encode_prompt` put in ``positive``, or None."""
    for _, opts in positive:
        if VIEW_PROMPTS_KEY in opts:
            return opts[VIEW_PROMPTS_KEY]
    return None


class ComfyGuidance:
    """SDS guidance through ComfyUI.

    Args:
        model: a ComfyUI MODEL (ModelPatcher). vae: a VAE that can encode (the SD VAE or TAESD).
        positive: CONDITIONING, or a dict view name -> CONDITIONING (``"front"``, ``"side"``,
            ``"back"``) for view-dependent prompts. negative: CONDITIONING.
        cfg: classifier-free guidance scale (50 in FlashTex).
        control: the :class:`SDSControl` of LightControlNetApply, or None. Its stage-1 strength and
            start/end range do not apply here: SDS anneals the strength itself over the whole run.
    """

    def __init__(self, model, positive, negative, vae, cfg: float, control: SDSControl | None = None):
        self.model = model
        self.vae = vae
        self.cfg = float(cfg)
        self.sampling = model.get_model_object("model_sampling")
        self.latent_format = model.get_model_object("latent_format")
        self._check()
        self.controls: list = []
        self._encoder = None
        memo: dict[int, object] = {}
        positives = positive if isinstance(positive, dict) else {None: positive}
        self.positive = {k: self._attach(v, control, memo) for k, v in positives.items()}
        self.negative = self._attach(negative, control, memo)

    def _check(self) -> None:
        name = type(self.model.model).__name__
        if not isinstance(self.sampling, comfy.model_sampling.EPS):  # EPS, V_PREDICTION, EDM, X0
            raise ValueError(
                f"the model ({name}) predicts with {type(self.sampling).__name__} sampling; SDS "
                "here supports noise (eps) and v-prediction models: SD1.5 and its fine-tunes, SD2.x, SDXL"
            )
        if not isinstance(self.latent_format, SUPPORTED_LATENTS):
            raise ValueError(
                f"the model ({name}) uses {type(self.latent_format).__name__} latents; supported: "
                "SD1.x/2.x and SDXL latents"
            )
        if self.vae is None or not hasattr(self.vae.first_stage_model, "encode"):
            raise ValueError(
                "the VAE cannot encode images; connect the checkpoint's VAE or TAESD (vae_approx)"
            )
        if (
            getattr(self.vae, "latent_dim", 2) != 2
            or self.vae.latent_channels != self.latent_format.latent_channels
        ):
            raise ValueError(
                f"the VAE makes {self.vae.latent_channels}-channel latents but the model ({name}) takes "
                f"{self.latent_format.latent_channels}; use the VAE (or TAESD) of the model's family"
            )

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
            model = vae.first_stage_model
            skip = {id(getattr(model, n)): None for n in DECODER_PARTS if getattr(model, n, None) is not None}
            self._encoder = copy.deepcopy(model, memo=skip).requires_grad_(False)
        x = vae.process_input(images.movedim(-1, 1)).to(vae.device, vae.vae_dtype)
        return self.latent_format.process_in(self._encoder.encode(x).float())

    def alpha_bar(self, t: float) -> float:
        sigma = float(self.sampling.percent_to_sigma(1.0 - t))
        return 1.0 / (1.0 + sigma * sigma)

    def predict_noise(self, latents, t, noise, control_image, control_strength, view_names):
        sigma = float(self.sampling.percent_to_sigma(1.0 - t))
        eps = torch.empty_like(latents)
        groups: dict = {}
        for i, name in enumerate(view_names or [None] * latents.shape[0]):
            groups.setdefault(name if name in self.positive else None, []).append(i)
        for name, index in groups.items():
            idx = torch.tensor(index, device=latents.device)
            hint = (
                None if control_image is None else control_image[idx.to(control_image.device)].movedim(-1, 1)
            )
            eps[idx] = self._predict(
                latents[idx], sigma, noise[idx], self.positive[name], hint, control_strength
            )
        return eps

    def _predict(self, latents, sigma, noise, positive, hint, strength) -> torch.Tensor:
        for c in self.controls:
            if hint is not None:
                c.cond_hint_original = hint.float()
            c.cond_hint = None  # ComfyUI caches the resized hint until the shape changes
            c.strength = float(strength)
        out: dict[str, torch.Tensor] = {}

        def one_call(model, x, sigmas, extra_args=None, callback=None, disable=None):
            x0 = model(x, sigmas[0] * x.new_ones(x.shape[0]), **(extra_args or {}))
            out["eps"] = (x - x0) / sigmas[0]
            return x0

        guider = comfy.samplers.CFGGuider(self.model)
        guider.set_conds(positive, self.negative)
        guider.set_cfg(self.cfg)
        sigmas = torch.tensor([sigma, 0.0])
        # The guider takes VAE-space latents and applies the model's latent scaling itself.
        guider.sample(
            noise,
            self.latent_format.process_out(latents),
            comfy.samplers.KSAMPLER(one_call),
            sigmas,
            disable_pbar=True,
            seed=0,
        )
        return out["eps"].float().to(latents.device)
