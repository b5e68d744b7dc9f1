"""The settings of a stage-2 run; defaults are the paper's and the official code's (docs/design.md)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

SPECULAR_MODELS = ("split_sum", "sampled")


@dataclass(frozen=True)
class OptimizeConfig:
    """Settings of a run: the loop's own (iterations, lr, resolution, seed, backend, the shared
    draw's reg_points / reg_offset) and the terms' (weights, jitters, occlusion), which
    :func:`~flashtex.stage2.train.train_texture` hands each term (``ReconstructionTerm.from_config``):
    no term reads them from the step. Defaults are the paper's / the official code's
    (docs/design.md)."""

    iterations: int = 400
    lr: float = 0.01
    resolution: int = 512
    # Orbit jitter absorbs the misalignment of generated views; pixel jitter (a shift within the
    # pixel, in pixels) fits each pixel's whole area, as cameras and renderers record it. Without
    # either, the field is only ever seen at the same pixel centres and is free between them.
    jitter_deg: float = 1.0
    pixel_jitter: float = 1.0
    lambda_recon: float = 1000.0
    ssim_weight: float = 0.2
    lambda_reg: float = 10.0
    # Material priors (flashtex.stage2.priors): what one light cannot decide. Weights chosen
    # by the Blender benchmark (docs/benchmarks.md, "Fidelity against Blender"): they took a dielectric's
    # recovered metallic from 0.25 to 0.03 and raised held-out PSNR on every asset.
    lambda_metallic_binary: float = 10.0
    lambda_roughness_smooth: float = 100.0
    lambda_bump: float = 10.0
    # Fill of the surface no reference view sees, from the nearest seen surface
    # (flashtex.stage2.fill): without it, a reference-only run leaves those parts as its hash grid has
    # them. With SDS it runs in the warm-up only: then SDS paints them.
    lambda_fill: float = 10.0
    # Shadows in the reconstruction's forward model (flashtex.render.occlusion): for references from a
    # path tracer or photos, whose shadows would otherwise be painted into the albedo. Off by
    # default: LightControlNet's images follow its conditioning, which has none.
    occlusion: bool = False
    # The share of the reference views' pixels a reconstruction step shades, in random tiles
    # (flashtex.stage2.pixel_tiles): 1 shades every pixel. Below 1 a step costs about that share,
    # which is what makes a CPU run fast; on a GPU every pixel costs little (auto_pixel_fraction).
    pixel_fraction: float = 1.0
    # The reconstruction's specular (flashtex.render.sampled_specular): "split_sum", one lookup of
    # the sky along the mirror direction, or "sampled", which also finds the mesh in the way of
    # each pixel's lobe by specular_samples samples a step and lights those directions with what
    # the reference views see there: the reflections of one part in another, which metals show.
    specular: str = "split_sum"
    specular_samples: int = 8  # in two independent halves (the reconstruction's unbiased L2)
    reg_offset: float = 0.01
    reg_points: int = 16384
    seed: int = 0
    backend: str = "auto"

    def validate(self) -> None:
        if self.iterations < 1:
            raise ValueError(f"iterations must be >= 1. Got {self.iterations}")
        if not 16 <= self.resolution <= 2048:
            raise ValueError(f"resolution must be in [16, 2048]. Got {self.resolution}")
        if self.lr <= 0:
            raise ValueError(f"lr must be > 0. Got {self.lr}")
        if not self.lambda_fill >= 0:
            raise ValueError(f"lambda_fill must be >= 0. Got {self.lambda_fill}")
        if not 0 < self.pixel_fraction <= 1:
            raise ValueError(f"pixel_fraction must be in (0, 1]. Got {self.pixel_fraction}")
        if self.specular not in SPECULAR_MODELS:
            raise ValueError(f"specular must be one of {list(SPECULAR_MODELS)}. Got {self.specular!r}")
        if not 1 <= self.specular_samples <= 64:
            raise ValueError(f"specular_samples must be in [1, 64]. Got {self.specular_samples}")
        if not 0 <= self.pixel_jitter <= 4:
            raise ValueError(f"pixel_jitter must be in [0, 4] pixels. Got {self.pixel_jitter}")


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
