"""Where a stage-2 run's CPU time goes, by function: the profile to choose speed levers by.

    .venv/bin/python bench/profile_stage2.py [--steps 6] [--resolution 512] [--top 25]
        [--mesh vase|hard-surface] [--pixel-fraction 1.0]

Runs ``train_texture`` as the reference-images workflow has it (4 reference views, occlusion on,
the fill at its default weight, a fresh HashGridField) on the built-in vase with the demo's
striped material (``--mesh hard-surface``: the fidelity benchmark's machined part and its
checker), its references rendered by the pack itself, for ``--steps`` iterations under cProfile
(set-up included: the occlusion maps, the fill's pairs), and prints the pack's functions and
torch's backward and optimiser step by cumulative time, with their share of the run.
(``torch.profiler`` ran this machine out of its 24 GiB within three steps.) The figures are
measurements to choose levers by, not a benchmark of a change (that is ``bench_cpu_speed.py``,
old against new in one run).
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fidelity_cases import hard_surface_mesh  # noqa: E402

from flashtex.light.builtin import default_light  # noqa: E402
from flashtex.mesh.vase import vase_mesh  # noqa: E402
from flashtex.render.cameras import canonical_cameras  # noqa: E402
from flashtex.render.gbuffer import RenderMesh, render_views  # noqa: E402
from flashtex.stage2.config import OptimizeConfig  # noqa: E402
from flashtex.stage2.train import train_texture  # noqa: E402
from flashtex.texture.bake import ensure_uv  # noqa: E402
from flashtex.texture.hashgrid import HashGridField  # noqa: E402
from flashtex.texture.procedural import ProceduralField  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--top", type=int, default=25)
    parser.add_argument("--mesh", choices=("vase", "hard-surface"), default="vase")
    parser.add_argument("--pixel-fraction", type=float, default=1.0, help="OptimizeConfig.pixel_fraction")
    args = parser.parse_args()
    if args.mesh == "vase":
        base = vase_mesh()
        truth = ProceduralField("stripes", frequency=5.0, roughness=0.35, metallic=0.0)
    else:
        base = hard_surface_mesh()
        truth = ProceduralField("checker", 2.5, roughness=0.45, metallic=0.0)
    uv_mesh = ensure_uv(base, "auto", 2048)
    mesh = RenderMesh.from_mesh(uv_mesh)
    cams, light = canonical_cameras(), default_light()
    references = render_views(mesh, truth, cams, light, args.resolution)
    config = OptimizeConfig(
        iterations=args.steps, resolution=args.resolution, occlusion=True, jitter_deg=0.0,
        pixel_fraction=args.pixel_fraction,
    )  # fmt: skip
    profiler = cProfile.Profile()
    t0 = time.perf_counter()
    profiler.enable()
    train_texture(uv_mesh, HashGridField(), references, cams, light, config, warmup=args.steps)
    profiler.disable()
    wall = time.perf_counter() - t0
    stats = pstats.Stats(profiler)
    print(f"{args.steps} steps in {wall:.1f} s ({wall / args.steps:.2f} s a step, set-up included)")
    print(f"{'function':70s} {'cum s':>8s} {'share':>7s} {'calls':>7s}")
    rows = []
    for (file, line, func), (_, calls, _, cum, _) in stats.stats.items():
        ours = "/flashtex/" in file
        if ours or func in ("backward", "_engine_run_backward", "step") and "torch" in file:
            where = file.split("/flashtex/")[-1] if ours else "torch:" + file.split("/torch/")[-1]
            rows.append((cum, f"{where}:{line} {func}", calls))
    for cum, name, calls in sorted(rows, reverse=True)[: args.top]:
        print(f"{name[:70]:70s} {cum:8.2f} {cum / wall:7.1%} {calls:7d}")


if __name__ == "__main__":
    main()
