"""What SDSOptimize runs, assembled from the graph's parts: the stage-2 settings, the SDS guidance
recipe, and the call into :func:`flashtex.stage2.train.train_texture`."""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass, field

import torch

from ..flashtex.core.budget import occlusion_bytes, train_bytes
from ..flashtex.stage2.config import compose_recipe
from ..flashtex.stage2.sds import SDSConfig
from ..flashtex.stage2.train import train_texture
from ..flashtex.texture.bake import ensure_uv
from ._common import keep_device, progress, work_device
from ._guidance import ComfyGuidance, SDSControl, check_servable, view_conditionings
from ._inputs import check_memory


@dataclass(frozen=True)
class Stage2Settings:
    """FlashTex Stage2Settings' output: :class:`OptimizeConfig` fields to set (the warm-up and the
    pixels a step among them; ``pixel_fraction`` None: the device's own)."""

    config: dict = field(default_factory=dict)


@dataclass(frozen=True)
class SDSGuidanceRecipe:
    """FlashTex SDSGuidance's output: the parts of an SDS guidance, built afresh in each
    SDSOptimize run (:meth:`build`), so nothing cached between runs is ever changed."""

    model: object
    positive: list | dict  # CONDITIONING, or view name -> CONDITIONING (view prompts)
    negative: list
    vae: object
    control: SDSControl | None
    sds: SDSConfig

    def build(self) -> ComfyGuidance:
        return ComfyGuidance(self.model, self.positive, self.negative, self.vae, self.sds.cfg, self.control)


def guidance_recipe(
    model, positive, negative, vae, control: SDSControl | None, views: dict | None = None, **knobs
) -> SDSGuidanceRecipe:
    """The recipe of the connected model's SDS guidance; ``knobs`` are :class:`SDSConfig` fields
    (``cfg`` among them).
    ``views``: CONDITIONING per view name; default: the view prompts FlashTex TextEncode put in
    ``positive``, else ``positive`` for every view.

    Raises:
        ValueError: a model SDS cannot serve (:func:`check_servable`: before any work), or a
            ControlNet on the conditioning without ``control`` (naming the fix).
    """
    check_servable(model, vae)
    if control is None and any("control" in opts for _, opts in [*positive, *negative]):
        raise ValueError(
            "the conditioning carries a ControlNet but sds_control is not connected, so every SDS view "
            "would be conditioned on the stage-1 sheet; connect LightControlNetApply's sds_control"
        )
    positives = views or view_conditionings(positive) or positive
    mode = control.mode if control is not None else None
    sds = SDSConfig.for_condition(mode, view_prompts=isinstance(positives, dict), **knobs)
    sds.validate()
    return SDSGuidanceRecipe(model, positives, negative, vae, control, sds)


def run_stage2(
    mesh,
    texture,
    reference_views: torch.Tensor,
    iterations: int,
    resolution: int,
    seed: int,
    views=None,
    light=None,
    guidance: SDSGuidanceRecipe | None = None,
    settings: Stage2Settings | None = None,
    node: str = "FlashTex SDSOptimize",
    reference_masks: torch.Tensor | None = None,
) -> tuple[torch.nn.Module, object]:
    """Train a copy of ``texture`` on the mesh; returns it (on ComfyUI's intermediate device) and
    the mesh with the UVs its bump was trained on. Call inside the node's error wording."""
    if not isinstance(texture, torch.nn.Module):
        raise ValueError("texture must be a trainable field (HashGridTexture), not a fixed pattern")
    settings = settings or Stage2Settings()
    # ComfyUI runs nodes in inference mode; the inputs' tensors are inference tensors, which
    # autograd refuses. Copies made with inference mode off are ordinary tensors.
    with torch.inference_mode(False), torch.enable_grad(), work_device() as device:
        run = {"iterations": iterations, "resolution": resolution, "seed": seed}
        config = compose_recipe(device, **{**settings.config, **run})
        rendered = len(reference_views) + (guidance.sds.batch_size if guidance is not None else 0)
        need = train_bytes(rendered, resolution)
        if config.occlusion:
            need += occlusion_bytes(len(reference_views), resolution)
        task = f"training on {rendered} views at {resolution}x{resolution}"
        check_memory(device, task, need, 0, "resolution or batch_size")
        uv_mesh = ensure_uv(mesh, "auto", 2048)
        plan = f"SDS after {config.warmup} warm-up steps" if guidance is not None else "reference views only"
        logging.info(
            f"{node}: {iterations} iterations at {resolution}^2 on {device}, {plan}, "
            f"{config.fraction:.0%} of the reference pixels a step"
        )
        logging.info(f"{node}: training on one UV set: {uv_mesh.uv_source}")
        result = train_texture(
            uv_mesh,
            texture,
            reference_views.clone(),
            cameras=copy.deepcopy(views),
            light=copy.deepcopy(light),
            config=config,
            guidance=None if guidance is None else guidance.build(),
            sds=None if guidance is None else guidance.sds,
            device=device,
            on_step=progress(iterations),
            masks=None if reference_masks is None else reference_masks.clone(),
        )
        return result.field.to(keep_device()), uv_mesh
