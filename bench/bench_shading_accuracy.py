"""Benchmark: split-sum shading against a Monte Carlo ground truth, plus construction/shading timings.

A unit sphere seen from a camera on +Z (5 units away) is shaded with
:func:`flashtex.render.shading.shade` (glTF's BRDF, Sample Viewer style) and with
:func:`flashtex.render.shading_reference.shade_monte_carlo` (brute-force ``brdf_ggx * radiance *
n.l``) under the same environment, for roughness 0.1 ... 1 and metallic 0 and 1. The Monte Carlo
integral weighs the dielectric's diffuse as :func:`shade` does (``diffuse_weight="energy"``): these
columns measure the split-sum integration. Printed per case:

* ``image``: relative L1 error of the whole sphere image, ``sum |split - mc| / sum |mc|``;
* ``n.v-wtd``: the same with each pixel weighted by n.v (grazing pixels count less);
* ``n.v>=0.9``: the same over the pixels within ~26 degrees of facing the camera, where the
  split-sum assumption n = v = r nearly holds;
* ``mc noise``: the image error between two Monte Carlo runs with different seeds;
* ``gltf img``, ``gltf nv``: image and n.v >= 0.9 errors against the Monte Carlo integral of glTF's
  literal ``fresnel_mix``, the diffuse weighted by ``1 - F(v.h)`` per sample
  (``diffuse_weight="fresnel"``): the model difference of the energy split on top of the
  integration error (dielectrics only; a metal has no diffuse layer, so the columns repeat).

``--brightness`` prints the mean of ``shade / shade_condition`` over the sphere for white
materials: how much the glTF BRDF changes a render against FlashTex's own (the old) shading.

Then (``--timings``) the construction time of an :class:`~flashtex.light.prefiltered.EnvironmentLight`
from a 512 x 256 map and of ``shade`` on 1M pixels, forward and forward + backward (medians).

    .venv/bin/python bench/bench_shading_accuracy.py [--env studio|outdoor] [--height 64]
        [--grid 24] [--samples 4096] [--timings] [--brightness]

The test ``tests/flashtex/test_shading.py`` imports :func:`sphere_pixels` and
:func:`split_sum_errors` from here.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flashtex.light.builtin import outdoor_environment, studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.render.shading import shade, shade_condition
from flashtex.render.shading_reference import shade_monte_carlo

ROUGHNESS = (0.1, 0.3, 0.5, 0.7, 1.0)
METALLIC = (0.0, 1.0)
ALBEDO = (0.8, 0.6, 0.4)
NEAR_NORMAL = 0.9
ENVIRONMENTS = {"studio": studio_environment, "outdoor": outdoor_environment}


def sphere_pixels(grid: int = 24, distance: float = 5.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Unit normals and view directions of a unit sphere at the origin seen from ``(0, 0, distance)``.

    The points are a ``grid x grid`` lattice over the disc x^2 + y^2 < 0.97 (the outermost rim,
    where n.v -> 0, is left out), lifted onto the front of the sphere.

    Returns:
        ``(normal, view_dir)``, (P, 3) float32 each; view_dir points from the surface to the camera.
    """
    t = torch.linspace(-1.0, 1.0, grid)
    y, x = torch.meshgrid(-t, t, indexing="ij")
    inside = x * x + y * y < 0.97
    x, y = x[inside], y[inside]
    normal = torch.stack([x, y, torch.sqrt(1.0 - x * x - y * y)], dim=-1)
    view = torch.tensor([0.0, 0.0, distance]) - normal
    return normal, view / view.norm(dim=-1, keepdim=True)


def _relative_l1(a: torch.Tensor, b: torch.Tensor, weight: torch.Tensor | None = None) -> float:
    err, ref = (a - b).abs().sum(-1), b.abs().sum(-1)
    if weight is not None:
        err, ref = err * weight, ref * weight
    return float(err.sum() / ref.sum())


def split_sum_errors(
    light: EnvironmentLight,
    roughness: float,
    metallic: float,
    grid: int = 24,
    samples: int = 4096,
    seed: int = 1,
    noise: bool = False,
    diffuse_weight: str = "energy",
) -> dict[str, float]:
    """Errors of ``shade`` against ``shade_monte_carlo`` on the sphere of :func:`sphere_pixels`.

    Args:
        diffuse_weight: of the Monte Carlo integral (:func:`flashtex.render.shading_reference.brdf_ggx`).

    Returns:
        ``{"image", "weighted", "normal"}`` relative L1 errors (see the module docstring), and
        ``"noise"`` with ``noise=True`` (a second Monte Carlo run, seed + 1).
    """
    normal, view = sphere_pixels(grid)
    albedo = torch.tensor(ALBEDO).expand_as(normal)
    m = torch.full_like(normal[:, :1], metallic)
    r = torch.full_like(normal[:, :1], roughness)
    truth = shade_monte_carlo(
        normal, view, albedo, m, r, light, samples=samples, seed=seed, diffuse_weight=diffuse_weight
    )
    split = shade(normal, view, albedo, m, r, light)
    n_dot_v = (normal * view).sum(-1)
    out = {
        "image": _relative_l1(split, truth),
        "weighted": _relative_l1(split, truth, n_dot_v),
        "normal": _relative_l1(split, truth, (n_dot_v >= NEAR_NORMAL).float()),
    }
    if noise:
        again = shade_monte_carlo(
            normal, view, albedo, m, r, light, samples=samples, seed=seed + 1, diffuse_weight=diffuse_weight
        )
        out["noise"] = _relative_l1(again, truth)
    return out


def brightness_ratio(light: EnvironmentLight, roughness: float, metallic: float, grid: int = 24) -> float:
    """Mean over the sphere of ``shade / shade_condition`` (channel mean) for a white material."""
    normal, view = sphere_pixels(grid)
    white = torch.ones_like(normal)
    m = torch.full_like(normal[:, :1], metallic)
    r = torch.full_like(normal[:, :1], roughness)
    new = shade(normal, view, white, m, r, light).mean(-1)
    old = shade_condition(normal, view, white, m, r, light).mean(-1)
    return float((new / old).mean())


def _median_time(fn, repeats: int) -> float:
    fn()  # warm-up: first-call allocations, the FG table
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def timings(repeats: int = 5) -> None:
    env = studio_environment(256)
    build = _median_time(lambda: EnvironmentLight(env), repeats)
    light = EnvironmentLight(env)
    gen = torch.Generator().manual_seed(0)
    count = 1 << 20
    normal = torch.nn.functional.normalize(torch.randn(count, 3, generator=gen), dim=-1)
    view = torch.nn.functional.normalize(normal + torch.rand(count, 3, generator=gen), dim=-1)
    albedo, metallic, rough = torch.rand(count, 3), torch.rand(count, 1), torch.rand(count, 1)
    forward = _median_time(lambda: shade(normal, view, albedo, metallic, rough, light), repeats)
    params = [t.clone().requires_grad_(True) for t in (normal, albedo, metallic, rough)]

    def step():
        n, a, m, r = params
        shade(n, view, a, m, r, light).sum().backward()

    backward = _median_time(step, repeats)
    print(f"\ntimings ({torch.get_num_threads()} threads, median of {repeats}):")
    print(f"  EnvironmentLight(512 x 256):           {build:.3f} s")
    print(f"  shade, 1M pixels, forward:             {forward:.3f} s")
    print(f"  shade, 1M pixels, forward + backward:  {backward:.3f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", choices=sorted(ENVIRONMENTS), default="studio")
    parser.add_argument("--height", type=int, default=64, help="rows of the environment map")
    parser.add_argument("--grid", type=int, default=24)
    parser.add_argument("--samples", type=int, default=4096)
    parser.add_argument("--timings", action="store_true")
    parser.add_argument("--brightness", action="store_true")
    args = parser.parse_args()

    light = EnvironmentLight(ENVIRONMENTS[args.env](args.height))
    pixels = len(sphere_pixels(args.grid)[0])
    size = f"{2 * args.height} x {args.height}"
    print(f"{args.env} environment {size}, {pixels} sphere pixels, {args.samples} Monte Carlo samples")
    if args.brightness:
        print("shade / shade_condition, white base colour, sphere mean:")
        for metallic in (0.0, 0.5, 1.0):
            ratios = " ".join(
                f"r{r:.1f} {brightness_ratio(light, r, metallic, args.grid):.3f}" for r in ROUGHNESS
            )
            print(f"  metallic {metallic:.1f}: {ratios}")
    header = ("roughness", "metallic", "image", "n.v-wtd", "n.v>=0.9", "mc noise", "gltf img", "gltf nv")
    print(" ".join(f"{h:>8}" for h in header))
    for roughness in ROUGHNESS:
        for metallic in METALLIC:
            e = split_sum_errors(light, roughness, metallic, args.grid, args.samples, noise=True)
            g = (
                e
                if metallic
                else split_sum_errors(
                    light, roughness, metallic, args.grid, args.samples, diffuse_weight="fresnel"
                )
            )
            print(
                f"{roughness:8.1f} {metallic:8.0f} {e['image']:8.1%} {e['weighted']:8.1%} "
                f"{e['normal']:8.1%} {e['noise']:8.1%} {g['image']:8.1%} {g['normal']:8.1%}"
            )
    if args.timings:
        timings()


if __name__ == "__main__":
    main()
