"""Benchmark: one stage-2 iteration (batch 4, 512^2) split into phases, and the hash grid itself.

Phases: visibility (rasterise + interpolate), field forward, shading (+ loss), backward,
optimiser step; medians over ``--steps``. Peak RSS of the process. The pure-torch hash grid
(vectorised over levels, custom scatter backward) is timed side by side with a per-level loop
baseline using autograd's own gather backward, on the same points in the same run.

    .venv/bin/python bench/bench_optimize.py [--resolution 512] [--steps 5]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flashtex.core.color import linear_to_display
from flashtex.light.builtin import studio_environment
from flashtex.light.prefiltered import EnvironmentLight
from flashtex.mesh.vase import vase_mesh
from flashtex.render.cameras import canonical_cameras
from flashtex.render.gbuffer import RenderMesh, surface
from flashtex.render.shading import perturb_normal, shade
from flashtex.stage2.reconstruction import jittered
from flashtex.texture.hashgrid import _PRIMES, HashGridEncoding, HashGridField


def per_level_loop(enc: HashGridEncoding, points: torch.Tensor) -> torch.Tensor:
    """Baseline: one level at a time, (P, 8, 3) corners per level, autograd gather backward."""
    x = ((points + 1) * 0.5).clamp(0, 1)
    outs = []
    corners = torch.tensor([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)])
    for level in range(enc.config.levels):
        res = int(enc.resolution[level])
        pos = x * res
        base = pos.floor().long().clamp(max=res - 1)
        frac = pos - base
        c = base[:, None, :] + corners  # (P, 8, 3)
        if bool(enc.dense[level]):
            idx = c[..., 0] + (res + 1) * (c[..., 1] + (res + 1) * c[..., 2])
        else:
            idx = ((c[..., 0] * 1) ^ (c[..., 1] * 2654435761) ^ (c[..., 2] * 805459861)) % int(
                enc.level_size[level]
            )
        idx = idx + int(enc.level_offset[level])
        w = torch.where(corners.bool(), frac[:, None, :], 1 - frac[:, None, :]).prod(-1)
        outs.append((enc.table[idx] * w[..., None]).sum(1))
    return torch.cat(outs, dim=1)


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def one_step(mesh, field, opt, cams, light, target, gen, R) -> tuple[dict[str, float], int]:
    """One reconstruction step, timed phase by phase."""
    surf, t_vis = timed(lambda: surface(mesh, jittered(cams, 1.0, gen), R, R))
    pts = surf.points[surf.mask]
    material, t_fwd = timed(lambda: field(pts))

    def shade_and_loss() -> torch.Tensor:
        n = surf.normals[surf.mask]
        if surf.tangents is not None:
            n = perturb_normal(n, surf.tangents[surf.mask], material["normal"])
        m = material
        rgb = shade(n, surf.view_dirs[surf.mask], m["albedo"], m["metallic"], m["roughness"], light)
        return ((linear_to_display(rgb) - target[surf.mask]) ** 2).mean()

    loss, t_shade = timed(shade_and_loss)
    opt.zero_grad(set_to_none=True)
    _, t_bwd = timed(loss.backward)
    _, t_step = timed(opt.step)
    times = {
        "visibility": t_vis,
        "field forward": t_fwd,
        "shading + loss": t_shade,
        "backward": t_bwd,
        "optimiser step": t_step,
    }
    return times, len(pts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--steps", type=int, default=5)
    args = ap.parse_args()
    assert _PRIMES[0] == 1
    mesh = RenderMesh.from_mesh(vase_mesh())
    light = EnvironmentLight(studio_environment())
    cams = canonical_cameras()
    field = HashGridField()
    opt = torch.optim.Adam(field.parameters(), lr=0.01, betas=(0.9, 0.99), eps=1e-15)
    gen = torch.Generator().manual_seed(0)
    R = args.resolution
    target = torch.rand(4, R, R, 3)
    phases: dict[str, list[float]] = {}
    for step in range(args.steps + 1):
        times, points_seen = one_step(mesh, field, opt, cams, light, target, gen, R)
        if step == 0:
            continue  # warm-up
        for k, v in times.items():
            phases.setdefault(k, []).append(v)
    med = {k: statistics.median(v) for k, v in phases.items()}
    total = sum(med.values())
    threads = torch.get_num_threads()
    print(f"stage-2 iteration, 4 views x {R}^2, {points_seen} visible points, torch threads {threads}")
    for k, v in med.items():
        print(f"  {k:16s} {v:7.3f} s  {v / total:5.1%}")
    print(f"  {'total':16s} {total:7.3f} s")
    print(f"peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")

    enc = field.encoding
    pts = torch.rand(262144, 3) * 2 - 1
    rows = {}
    for name, fn in (
        ("pack: int32, scatter backward", lambda: enc(pts)),
        ("baseline: autograd gather", lambda: per_level_loop(enc, pts)),
    ):
        times = []
        for _ in range(4):
            enc.table.grad = None
            t = time.perf_counter()
            out = fn()
            F.mse_loss(out, torch.zeros_like(out)).backward()
            times.append(time.perf_counter() - t)
        rows[name] = statistics.median(times[1:])
    print("hash grid forward+backward, 262144 points, 16 levels, 2^19 table (median of 3):")
    for k, v in rows.items():
        print(f"  {k:32s} {v:6.2f} s")
    a, b = rows["baseline: autograd gather"], rows["pack: int32, scatter backward"]
    print(f"  speed-up {a / b:.2f}x")
    cpu_levers(field, pts[:90000])


def index_select_forward(enc: HashGridEncoding, points: torch.Tensor) -> torch.Tensor:
    """The encoding's gather as CUDA runs it: index_select, then a weighted sum of (P, 8, F)."""
    x = ((points + 1.0) * 0.5).clamp(0.0, 1.0)
    outs = []
    for level in range(enc.config.levels):
        idx, w = enc._level_corners(x, level)
        feats = enc.table.index_select(0, idx.reshape(-1)).view(*idx.shape, enc.table.shape[1])
        outs.append((feats * w[..., None]).sum(1))
    return torch.cat(outs, 1)


def cpu_levers(field: HashGridField, pts: torch.Tensor, repeats: int = 7) -> None:
    """Side by side, medians: the CPU's embedding_bag gather against index_select, and Adam's
    fused kernel against its default (foreach) on the whole field."""
    enc = field.encoding
    with torch.no_grad():
        gathers = {
            "embedding_bag (CPU path)": lambda: enc(pts),
            "index_select (CUDA path)": lambda: index_select_forward(enc, pts),
        }
        rows = {k: [] for k in gathers}
        for _ in range(repeats):
            for k, fn in gathers.items():
                rows[k].append(timed(fn)[1])
    out = field.raw(pts)
    F.mse_loss(out, torch.zeros_like(out)).backward()
    kinds = {"fused (CPU path)": {"fused": True}, "foreach (default)": {"foreach": True}}
    opts = {k: torch.optim.Adam(field.parameters(), lr=1e-9, **kw) for k, kw in kinds.items()}
    steps = {k: [] for k in kinds}
    for _ in range(repeats):
        for k, opt in opts.items():
            steps[k].append(timed(opt.step)[1])
    print(f"hash grid forward, {len(pts)} points, no gradient (median of {repeats}):")
    for k, v in rows.items():
        print(f"  {k:32s} {statistics.median(v):6.3f} s")
    print(f"Adam step on the field's {sum(p.numel() for p in field.parameters())} parameters:")
    for k, v in steps.items():
        print(f"  {k:32s} {statistics.median(v):6.3f} s")


if __name__ == "__main__":
    main()
