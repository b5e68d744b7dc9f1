"""FlashTex stage 2 in one call: train a texture field on reference views, with SDS optional.

:func:`train_texture` is what the SDSOptimize node and ``python -m flashtex demo`` run. It puts
the mesh, the references, the cameras and the light on ``device``, builds the loss terms (the
reconstruction against the references, the albedo regulariser, the material priors, the fill of
what no reference sees, with ``lambda_parts`` one material a part (:mod:`.part_materials`: the
field starts at it) and, with a guidance, score distillation), runs
:func:`flashtex.stage2.loop.optimize_field` under a :class:`Schedule` (warm-up, then SDS and
reconstruction alternate) and reports progress with a preview image.

Conventions are those of :mod:`flashtex.stage2.loop`: references (N, H, W, 3) float32 display sRGB
in [0, 1], one per camera of ``cameras``; previews (H, W, 3) float32 display sRGB on the CPU.
"""

from __future__ import annotations

import copy
import logging
import time
from collections.abc import Callable
from dataclasses import asdict

import torch

from ..core.stage_times import STAGE_MESSAGES
from ..light.builtin import default_light
from ..light.prefiltered import EnvironmentLight
from ..mesh.parts import face_parts
from ..mesh.triangle_mesh import Mesh
from ..render.cameras import Cameras, canonical_cameras
from ..render.gbuffer import RenderMesh
from ..texture.ranges import ranges_of
from .config import OptimizeConfig, compose_recipe
from .context import StepContext
from .fill import UnseenFillTerm
from .loop import OptimizeResult, optimize_field
from .part_materials import PartAnchorTerm, fit_part_materials, start_field
from .priors import prior_terms
from .reconstruction import ReconstructionTerm, view_masks
from .regularisers import AlbedoSmoothnessTerm
from .schedule import Schedule
from .sds import Guidance, SDSConfig, SDSTerm

_log = logging.getLogger("flashtex")

# The kinds whose renders a progress preview shows, first choice first.
PREVIEW_KINDS = ("sds", "recon")


def train_texture(
    mesh: Mesh | RenderMesh,
    field: torch.nn.Module,
    references: torch.Tensor,
    cameras: Cameras | None = None,
    light: EnvironmentLight | None = None,
    config: OptimizeConfig | None = None,
    warmup: int | None = None,
    guidance: Guidance | None = None,
    sds: SDSConfig | None = None,
    device: torch.device | str = "cpu",
    on_step: Callable[[int, int, torch.Tensor | None], None] | None = None,
    preview_every: int = 10,
    masks: torch.Tensor | None = None,
) -> OptimizeResult:
    """Train a copy of ``field`` so the mesh's renders match ``references`` (and, with a
    ``guidance``, so random views score well under the diffusion model).

    Args:
        mesh: the mesh (with UVs, or the bump output is not trained: it needs tangents).
        field: the texture field (:mod:`flashtex.texture.field`, e.g. a HashGridField), on any device;
            it is not changed.
        references: (N, H, W, 3) display-sRGB views in [0, 1], on any device; or (N, H, W, 4)
            with alpha: pixels of alpha below 0.5 show no object and count for nothing.
        cameras: the N cameras of the references (default: FlashTex's canonical four).
        light: the light the references were made under (default: the built-in studio).
        config: the run's recipe (:class:`OptimizeConfig`: iterations, resolution, lr, weights,
            seed, warm-up); what depends on the device is filled in here (:func:`compose_recipe`).
        warmup: overrides ``config.warmup`` (reconstruction-only steps before SDS and
            reconstruction alternate).
        guidance: the diffusion model (:class:`flashtex.stage2.sds.Guidance`), or None for
            reconstruction only.
        sds: SDS settings (default :class:`SDSConfig`); :meth:`SDSConfig.for_condition` makes
            them for a ControlNet's condition mode.
        device: where the run happens (the guidance's own models stay where it keeps them).
        on_step: ``on_step(step, total, preview)`` after each step; ``preview`` is the first view
            of the latest render of the SDS term if it ran at that step, else of the
            reconstruction, every ``preview_every`` steps and at the last one (else None). An
            exception it raises ends the run.
        masks: (N, H, W) or (1, H, W) in [0, 1], 1 where a view shows the object (multiplied
            with the alpha): the rest is neither fitted nor counted as seen, and what no view
            shows is filled from the nearest surface one does (:mod:`flashtex.stage2.fill`).

    Returns:
        The trained copy, on ``device``, with its per-step losses.

    Raises:
        ValueError: references and cameras that do not match, or bad settings.
    """
    if preview_every < 1:
        raise ValueError(f"preview_every must be >= 1. Got {preview_every}")
    config = compose_recipe(device, **{**asdict(config or OptimizeConfig()),
                                       **({} if warmup is None else {"warmup": warmup})})  # fmt: skip
    cameras = cameras if cameras is not None else canonical_cameras()
    light = (light if light is not None else default_light()).to(device)
    rm = mesh.to(device) if isinstance(mesh, RenderMesh) else RenderMesh.from_mesh(mesh, device)
    references, masks = view_masks(references.to(device), masks)
    terms: list = [
        ReconstructionTerm.from_config(references, cameras, light, config, masks),
        AlbedoSmoothnessTerm(rm, config.lambda_reg),
    ]
    terms += prior_terms(
        rm, config.lambda_metallic_binary, config.lambda_roughness_smooth, config.lambda_bump
    )
    terms.append(UnseenFillTerm(cameras, config.lambda_fill, masks=masks))
    if config.lambda_parts > 0:
        field = _part_start(field, rm, terms[0], config, terms)
    if guidance is not None:
        terms.append(SDSTerm(guidance, light, sds or SDSConfig(), canonical=cameras))
    schedule = Schedule(warmup=config.warmup, alternate=guidance is not None)
    report = None
    if on_step is not None:

        def report(step: int, total: int, losses: dict) -> None:
            preview = None
            if step % preview_every == 0 or step == total:
                preview = _preview(terms, losses)
            on_step(step, total, preview)

    return optimize_field(field, rm, terms, config, schedule, on_step=report)


def _part_start(field: torch.nn.Module, rm: RenderMesh, recon: ReconstructionTerm, config: OptimizeConfig,
                terms: list) -> torch.nn.Module:  # fmt: skip
    """A copy of ``field`` started at one material a part of ``rm``, and the term that holds its
    metallic and roughness there appended to ``terms`` (:mod:`flashtex.stage2.part_materials`)."""
    face_part = torch.from_numpy(face_parts(rm.v_pos, rm.t_pos_idx)).to(rm.device)
    generator = torch.Generator().manual_seed(config.seed + 1)
    ctx = StepContext(0, field, rm, config, generator)
    table, seen = fit_part_materials(recon, ctx, face_part, ranges_of(field))
    t0 = time.perf_counter()
    started = copy.deepcopy(field).to(rm.device)
    start_field(started, rm, face_part, table, generator)
    _log.info(STAGE_MESSAGES["field start"], time.perf_counter() - t0)
    terms.append(PartAnchorTerm(rm, face_part, table, seen, config.lambda_parts))
    return started


def _preview(terms: list, ran: dict) -> torch.Tensor | None:
    """(H, W, 3) CPU copy of the first view of the latest render, by :data:`PREVIEW_KINDS`."""
    by_kind = {t.name: t for t in terms}
    for kind in PREVIEW_KINDS:
        term = by_kind.get(kind)
        if kind in ran and getattr(term, "last_render", None) is not None:
            return term.last_render[0].cpu()
    return None
