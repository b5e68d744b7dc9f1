"""Command-line entry points.

``python -m flashtex demo -o OUT.glb``: texture the bundled sample in this process (no ComfyUI).
``python -m flashtex texture MESH "PROMPT" -o OUT.glb``: one job through a running ComfyUI.
``python -m flashtex queue JOBS --workflow API.json --out DIR [--ray]``: many jobs over servers or Ray.
"""

from __future__ import annotations

import argparse
import os
import sys

from .client.cli import add_queue, add_texture
from .mesh.header import MESH_EXTENSIONS


def _demo(args: argparse.Namespace) -> int:
    from .core.devices import concrete
    from .demo import run_demo
    from .mesh.load import load_mesh

    try:
        concrete(args.device)
    except (RuntimeError, AssertionError, ValueError) as exc:
        print(f"flashtex demo: --device {args.device!r} cannot be used here: {exc}", file=sys.stderr)
        return 2
    mesh = load_mesh(args.mesh, up_axis=args.up_axis) if args.mesh else None
    out = os.path.abspath(args.output)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    run_demo(
        out,
        mesh,
        iterations=args.iterations,
        resolution=args.resolution,
        texture_size=args.texture_size,
        seed=args.seed,
        log=lambda s: print(s, flush=True),
        preview=args.preview,
        device=args.device,
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m flashtex", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="texture the bundled sample vase from 4 reference views; write a GLB")
    demo.add_argument("-o", "--output", required=True, help="GLB file to write")
    demo.add_argument("--mesh", help=f"use this mesh instead of the sample ({', '.join(MESH_EXTENSIONS)})")
    demo.add_argument("--up-axis", default="+Y", help="up axis of --mesh")
    demo.add_argument("--iterations", type=int, default=80)
    demo.add_argument("--resolution", type=int, default=256, help="render size per view during optimisation")
    demo.add_argument("--texture-size", type=int, default=1024, help="baked map size, 512..4096")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument(
        "--preview", help="also write PREVIEW.png and PREVIEW_relight.gif (an animated relight)"
    )
    demo.add_argument(
        "--device", default="cpu", help="torch device to run on: cpu (default), cuda, cuda:1, ..."
    )

    demo.set_defaults(run=_demo)
    add_texture(sub)
    add_queue(sub)

    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"flashtex {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"flashtex {args.command}: interrupted", file=sys.stderr)
        return 130
