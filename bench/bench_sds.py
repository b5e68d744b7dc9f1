"""Benchmark: one SDS iteration of stage 2 split into diffusion calls, encoder and the pack's own work.

A full-size SD1.5 UNet and SD1.5 ControlNet (random weights, fp32 on CPU, built by
tests/sd_test_models.py) run through the pack's ComfyUI guidance adapter (CFGGuider, CFG 50,
one call per iteration on a batch of 4 views at 512^2, i.e. 8 UNet + ControlNet evaluations);
the encoder is TAESD (random weights, the pack's recommended fast encoder). Per iteration,
medians over ``--steps``:

- diffusion: ``residual`` (UNet + ControlNet with CFG, through ComfyUI)
- encoder: TAESD forward, plus its share of the backward pass (timed by a separate backward
  through the encoder alone on the same batch)
- pack: everything else (random views, rasterising, conditioning render, field, shading,
  field backward, Adam)

    .venv/bin/python bench/bench_sds.py [--resolution 512] [--steps 3] [--threads 2]
    .venv/bin/python bench/bench_sds.py --encoders   # TAESD vs the SD VAE encoder, same batch

``--encoders`` times only the encoder part (forward + backward to the images through the
adapter's ``encode``) for TAESD and the full SD1.5 VAE encoder (random weights), side by side.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import comfy_inproc  # noqa: E402
import sd_test_models  # noqa: E402

from flashtex.light.builtin import studio_environment  # noqa: E402
from flashtex.light.prefiltered import EnvironmentLight  # noqa: E402
from flashtex.mesh.vase import vase_mesh  # noqa: E402
from flashtex.render.cameras import canonical_cameras  # noqa: E402
from flashtex.render.condition import render_light_condition  # noqa: E402
from flashtex.render.gbuffer import RenderMesh  # noqa: E402
from flashtex.stage2.config import OptimizeConfig  # noqa: E402
from flashtex.stage2.context import StepContext  # noqa: E402
from flashtex.stage2.sds import SDSConfig, SDSTerm  # noqa: E402
from flashtex.texture.hashgrid import HashGridField  # noqa: E402


def _no_sync() -> None:
    return None


class Timed:
    """Wraps a guidance object and records the seconds spent in each of its methods; ``sync`` waits
    for the device before each clock read (a CUDA synchronise; nothing on the CPU)."""

    def __init__(self, inner, sync: Callable[[], None] = _no_sync) -> None:
        self.inner = inner
        self.sync = sync
        self.seconds = {"encode": 0.0, "diffusion": 0.0}
        self.latents = None

    def _timed(self, key: str, call, *args):
        self.sync()
        t = time.perf_counter()
        out = call(*args)
        self.sync()
        self.seconds[key] += time.perf_counter() - t
        return out

    def encode(self, images):
        self.latents = self._timed("encode", self.inner.encode, images)
        return self.latents

    def residual(self, *args):
        return self._timed("diffusion", self.inner.residual, *args)


def sds_iterations(
    term: SDSTerm, timed: Timed, field, mesh, resolution: int, steps: int, gen: torch.Generator
) -> list[dict]:
    """Time ``steps`` SDS iterations of ``term`` (whose guidance is ``timed``) training ``field`` with
    Adam, after one warm-up iteration (it loads the models). Per iteration: ``total``, ``diffusion``
    (the guidance's residual), ``encoder`` (its forward in the step, plus its backward timed alone
    after a fresh forward of the same batch) and ``pack`` (everything else), in seconds."""
    opt = torch.optim.Adam(field.parameters(), lr=0.01)
    config = OptimizeConfig(resolution=resolution, iterations=400)
    rows = []
    with torch.enable_grad():
        for step in range(steps + 1):
            timed.seconds = {"encode": 0.0, "diffusion": 0.0}
            timed.sync()
            t = time.perf_counter()
            opt.zero_grad(set_to_none=True)
            term(StepContext(60 + step, field, mesh, config, gen)).backward()
            opt.step()
            timed.sync()
            total = time.perf_counter() - t
            # The step's encoder backward runs inside autograd's, so it is timed alone: a fresh
            # forward of the same batch (not counted: the step's forward already is), then its backward.
            latents = timed.inner.encode(term.last_render.clone().requires_grad_(True))
            timed.sync()
            tb = time.perf_counter()
            latents.sum().backward()
            timed.sync()
            row = {"total": total, "diffusion": timed.seconds["diffusion"],
                   "encoder": timed.seconds["encode"] + time.perf_counter() - tb}  # fmt: skip
            row["pack"] = total - row["diffusion"] - row["encoder"]
            print(f"step {step}: " + ", ".join(f"{k} {v:.2f} s" for k, v in row.items()), flush=True)
            if step:
                rows.append(row)
    return rows


def compare_encoders(g, res: int, reps: int) -> None:
    """Median forward + backward seconds of TAESD and the SD VAE encoder on one 4-view batch."""
    model = sd_test_models.tiny_unet_patcher()  # only its latent format and sampling are used
    cond = [[torch.zeros(1, 77, 768), {}]]
    images = torch.rand(4, res, res, 3, generator=torch.Generator().manual_seed(0))
    times = {}
    for name, vae in (("TAESD", sd_test_models.taesd_vae()), ("SD VAE", sd_test_models.sd_vae())):
        guide = g.ComfyGuidance(model, cond, cond, vae, 50.0)
        runs = []
        for _ in range(reps + 1):
            x = images.clone().requires_grad_(True)
            t = time.perf_counter()
            guide.encode(x).square().mean().backward()
            runs.append(time.perf_counter() - t)
        times[name] = statistics.median(runs[1:])
        print(f"{name:7s} encode forward + backward, 4 x {res}^2: {times[name]:.2f} s (median of {reps})")
    print(f"TAESD is {times['SD VAE'] / times['TAESD']:.1f}x faster than the SD VAE encoder")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--encoders", action="store_true", help="compare TAESD with the SD VAE encoder only")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    g = comfy_inproc.guidance_module()
    if args.encoders:
        compare_encoders(g, args.resolution, args.steps)
        return

    t0 = time.perf_counter()
    model = sd_test_models.full_sd15_unet_patcher()
    control_net = sd_test_models.full_sd15_controlnet()
    vae = sd_test_models.taesd_vae()
    print(f"built random full-size SD1.5 UNet + ControlNet + TAESD in {time.perf_counter() - t0:.1f} s")

    mesh = RenderMesh.from_mesh(vase_mesh())
    light = EnvironmentLight(studio_environment())
    res = args.resolution
    sheet = render_light_condition(mesh, canonical_cameras(), light, res, res)
    gen = torch.Generator().manual_seed(0)
    positive = [[torch.randn(1, 77, 768, generator=gen), {}]]
    negative = [[torch.randn(1, 77, 768, generator=gen), {}]]
    control = g.SDSControl(control_net, "light")
    positive, negative = g.apply_controlnet(positive, negative, control, sheet, 1.0, (0.0, 1.0))
    guidance = Timed(g.ComfyGuidance(model, positive, negative, vae, 50.0, control))

    term = SDSTerm(guidance, light, SDSConfig(canonical_every=0))
    rows = sds_iterations(term, guidance, HashGridField(), mesh, res, args.steps, gen)

    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    print(f"\nmedians over {len(rows)} SDS iterations, batch 4 at {res}^2, {args.threads} threads:")
    for k in ("diffusion", "encoder", "pack", "total"):
        print(f"  {k:10s} {med[k]:8.2f} s  {100 * med[k] / med['total']:5.1f} %")
    share = statistics.median(r["pack"] / r["total"] for r in rows)
    print(f"pack share, median over iterations: {100 * share:.1f} % (target <= 10 %)")
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:.2f} GiB")


if __name__ == "__main__":
    main()
