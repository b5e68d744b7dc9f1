"""The settings of a stage-2 run; defaults are the paper's and the official code's (docs/design.md)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch

from ..core.settings import check_settings, setting

SPECULAR_MODELS = ("split_sum", "sampled")
# SSIM's share of the reconstruction loss under each specular where ssim_weight is None.
SPECULAR_SSIM = {"split_sum": 0.2, "sampled": 0.0}


# Stage2Settings' pixels_per_step: the share of the reference views' pixels a step shades, None
# for the device's own (auto_pixel_fraction).
PIXELS_PER_STEP = {"auto": None, "all": 1.0, "half": 0.5, "quarter": 0.25, "eighth": 0.125}
RASTER_BACKENDS = ("auto", "nvdiffrast", "embree", "torch")  # flashtex.render.raster.BACKENDS


@dataclass(frozen=True)
class OptimizeConfig:
    """The recipe of a stage-2 run: the loop's settings (iterations, lr, resolution, seed, warm-up,
    backend, the shared draw's reg_points / reg_offset) and each term's (``term`` in a field's
    :class:`~flashtex.core.settings.Spec`: the reconstruction's weight, jitters, occlusion,
    pixels a step and specular; the regulariser's, the priors' and the fill's weights), which
    :func:`~flashtex.stage2.train.train_texture` hands each term (``ReconstructionTerm.from_config``).
    Every field is declared once, with its default, range, tooltip and the paper's value
    (:func:`~flashtex.core.settings.setting`); the nodes build their inputs from those
    declarations and :meth:`validate` checks them all. :func:`compose_recipe` fills in what
    depends on the device. Defaults are the paper's / the official code's (docs/design.md)."""

    iterations: int = setting(400, low=1, high=10000, paper=400, tooltip="Steps (paper: 400).")
    lr: float = setting(
        0.01, low=0.0, low_open=True, high=1.0, paper=0.01, widget={"min": 1e-5, "step": 0.001},
        tooltip="Adam learning rate (paper: 0.01).",
    )  # fmt: skip
    resolution: int = setting(
        512, low=16, high=2048, paper=512, widget={"min": 64, "step": 64},
        tooltip="Render size per view while training (paper: 512).",
    )  # fmt: skip
    # Orbit jitter absorbs the misalignment of generated views; pixel jitter (a shift within the
    # pixel, in pixels) fits each pixel's whole area, as cameras and renderers record it. Without
    # either, the field is only ever seen at the same pixel centres and is free between them.
    jitter_deg: float = setting(
        1.0, low=0.0, high=10.0, term="recon", widget={"step": 0.1},
        tooltip="Random orbit of the reference cameras, degrees: absorbs generated views' misalignment; "
        "0 for exact renders or photos at the views.",
    )  # fmt: skip
    pixel_jitter: float = setting(
        1.0, low=0.0, high=4.0, term="recon", widget={"step": 0.1},
        tooltip="Random shift within each pixel, pixels: fits each whole pixel, not its centre.",
    )  # fmt: skip
    lambda_recon: float = setting(
        1000.0, low=0.0, high=1e5, paper=1000.0, term="recon",
        tooltip="Weight of the reference-view loss (paper: 1000).",
    )  # fmt: skip
    # SSIM compares local means, variances and covariances. The sampled specular's render is a
    # Monte Carlo mean, whose noise SSIM reads as structure: with it the fit kept metals dark and
    # dielectric (docs/benchmarks.md, Metals). None: the specular's own (SPECULAR_SSIM).
    ssim_weight: float | None = setting(
        None, low=0.0, high=10.0, term="recon",
        tooltip="SSIM's share of that loss; none: 0.2 with the split sum, 0 with the sampled specular.",
    )  # fmt: skip
    lambda_reg: float = setting(
        10.0, low=0.0, high=1e5, paper=10.0, term="reg",
        tooltip="Weight of the albedo smoothness regulariser (paper: 10).",
    )  # fmt: skip
    # Material priors (flashtex.stage2.priors): what one light cannot decide. Weights chosen
    # by the Blender benchmark (docs/benchmarks.md, "Fidelity against Blender"): they took a dielectric's
    # recovered metallic from 0.25 to 0.03 and raised held-out PSNR on every asset.
    lambda_metallic_binary: float = setting(
        10.0,
        low=0.0,
        high=1e4,
        term="priors",
        tooltip="Pulls metallic to 0 or 1 (dark paint or dull metal?).",
    )
    lambda_roughness_smooth: float = setting(
        100.0, low=0.0, high=1e4, term="priors", tooltip="Keeps roughness smooth over the surface."
    )
    lambda_bump: float = setting(
        10.0, low=0.0, high=1e4, term="priors",
        tooltip="Keeps the normal map flat where the references ask for no relief.",
    )  # fmt: skip
    # One material a part (flashtex.stage2.part_materials): the field starts at each part's best
    # constant material and its metallic and roughness are held near it, which is what lets a
    # reconstruction tell a metal from a coloured dielectric (docs/benchmarks.md, "Metals"). Off
    # by default (a text prompt may paint one piece in several materials); the reference-images
    # workflow turns it on.
    lambda_parts: float = setting(
        0.0, low=0.0, high=1e4, term="parts",
        tooltip="Holds each separate piece of the mesh near one metallic and roughness, fitted to the "
        "reference views first: what tells copper from orange paint. 0: off, for a mesh whose pieces mix "
        "materials (a scan, a one-piece model of metal and paint) or whose metal pieces interlock (a "
        "chain): on the benchmark's two chains 100 cost 1.8 and 2.5 dB.",
    )  # fmt: skip
    # Fill of the surface no reference view sees, from the nearest seen surface
    # (flashtex.stage2.fill): without it, a reference-only run leaves those parts as its hash grid has
    # them. With SDS it runs in the warm-up only: then SDS paints them.
    lambda_fill: float = setting(
        10.0, low=0.0, high=1e4, term="fill",
        tooltip="Paints what no reference view sees like the nearest surface a view sees; with SDS only in "
        "the warm-up (then SDS paints it). 0: leave it as the field starts.",
    )  # fmt: skip
    # Shadows in the reconstruction's forward model (flashtex.render.occlusion): for references from a
    # path tracer or photos, whose shadows would otherwise be painted into the albedo. Off by
    # default: LightControlNet's images follow its conditioning, which has none.
    occlusion: bool = setting(
        False, term="recon",
        tooltip="Shadows in the reconstruction: on for path-traced or photographed references, so their "
        "contact shadows stay out of the albedo; off for LightControlNet's sheets.",
    )  # fmt: skip
    # The share of the reference views' pixels a reconstruction step shades, in random tiles
    # (flashtex.stage2.pixel_tiles): 1 shades every pixel. Below 1 a step costs about that share,
    # which is what makes a CPU run fast; on a GPU every pixel costs little. None: the device's
    # own (auto_pixel_fraction), filled in by compose_recipe.
    pixel_fraction: float | None = setting(
        None, low=0.0, low_open=True, high=1.0, term="recon", ui_choices=PIXELS_PER_STEP,
        ui_name="pixels_per_step",
        tooltip="Share of the reference views' pixels a step shades, in random tiles (every pixel is "
        "fitted over the run). auto: on the CPU a quarter up to 512^2 (a step then costs about a quarter), "
        "less for larger views (1024^2: an eighth); all on a GPU, where every pixel costs little.",
    )  # fmt: skip
    # The reconstruction's specular (flashtex.render.sampled_specular): "split_sum", one lookup of
    # the sky along the mirror direction, or "sampled", which also finds the mesh in the way of
    # each pixel's lobe by specular_samples samples a step and lights those directions with what
    # the reference views see there: the reflections of one part in another, which metals show.
    specular: str = setting(
        "split_sum", choices=SPECULAR_MODELS, term="recon",
        tooltip="The reconstruction's specular. split_sum: the sky along the mirror direction. sampled: also "
        "the parts of the mesh each pixel's reflection sees, lit as the reference views show them (fitted "
        "without SSIM, which would read its noise as detail); with one material a part it fitted the "
        "Blender benchmark's metal asset 0.3-0.8 dB closer than the split sum, in 1.6x a run's time "
        "(docs/benchmarks.md, Metals).",
    )  # fmt: skip
    specular_samples: int = setting(
        8, low=1, high=64, term="recon", tooltip="Lobe samples a pixel a step, in two independent halves."
    )
    reg_offset: float = setting(
        0.01, low=1e-5, high=1.0, tooltip="The regulariser's 3D offset (normalised units)."
    )
    reg_points: int = setting(
        16384, low=1, high=1 << 22, tooltip="Surface points the regularisers draw a step."
    )
    seed: int = setting(
        0, low=0, high=2**31 - 1,
        tooltip="Seeds views, light turns and noise: the same seed gives the same result on CPU.",
    )  # fmt: skip
    backend: str = setting("auto", choices=RASTER_BACKENDS, tooltip="The rasteriser.")
    warmup: int = setting(
        50, low=0, high=10000, paper=50, tooltip="Reconstruction-only steps before SDS (official code: 50)."
    )

    def validate(self) -> None:
        """Raise ValueError for the first field outside its declared range or choices."""
        check_settings(self)

    @property
    def fraction(self) -> float:
        """The share of pixels a step shades (1 where :func:`compose_recipe` has not filled it in)."""
        return 1.0 if self.pixel_fraction is None else self.pixel_fraction


def compose_recipe(device: torch.device | str, **settings) -> OptimizeConfig:
    """The run's recipe: :class:`OptimizeConfig` of ``settings`` (field values; unknown names are
    an error) with the defaults that depend on something else filled in (``pixel_fraction`` None:
    the device's, :func:`auto_pixel_fraction`; ``ssim_weight`` None: the specular's), checked. The
    demo, the nodes and the benches all call this.

    Example:
        >>> compose_recipe("cpu", resolution=1024).pixel_fraction
        0.125
        >>> compose_recipe("cpu").ssim_weight, compose_recipe("cpu", specular="sampled").ssim_weight
        (0.2, 0.0)
    """
    config = OptimizeConfig(**settings)
    config.validate()
    if config.pixel_fraction is None:
        config = replace(config, pixel_fraction=auto_pixel_fraction(device, config.resolution))
    if config.ssim_weight is None:
        config = replace(config, ssim_weight=SPECULAR_SSIM[config.specular])
    return config


CPU_QUARTER_UP_TO = 512  # views up to this size shade a quarter of their pixels a step on the CPU


def auto_pixel_fraction(device: torch.device | str, resolution: int = CPU_QUARTER_UP_TO) -> float:
    """The share of the reference views' pixels a step shades on ``device`` by default.

    On the CPU, where a step's cost is its pixels (bench/bench_cpu_speed.py): a quarter up to
    512^2, and for larger views a share that falls with the side, so the pixels a step shades grow
    with the side, not the area (1024^2: an eighth, twice 512^2's pixels). Measured at 60
    iterations (bench/bench_view_size.py, median of 3): 1.87x the time of 4 x 512^2, the fit within 0.3 dB;
    a sixteenth (512^2's pixel count) costs 1.35x but fits 3 dB worse. Every pixel on a GPU, where
    they cost little and the full images keep the GPU path as it was measured.

    Example:
        >>> auto_pixel_fraction("cpu"), auto_pixel_fraction("cpu", 1024), auto_pixel_fraction("cuda", 1024)
        (0.25, 0.125, 1.0)
    """
    if torch.device(device).type != "cpu":
        return 1.0
    return 0.25 * min(1.0, CPU_QUARTER_UP_TO / resolution)
