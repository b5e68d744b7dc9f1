"""Command-line entry points.

``python -m flashtex demo -o OUT.glb``: texture the bundled sample in this process (no ComfyUI).
``python -m flashtex texture MESH "PROMPT" -o OUT.glb``: one job through a running ComfyUI.
``python -m flashtex queue JOBS --workflow API.json --out DIR``: many jobs over one or more servers.
"""

from __future__ import annotations

import argparse
import os
import sys

from .batch import DEFAULT_WORKFLOW, MESH_EXTENSIONS
from .comfy_client import DEFAULT_URL

QUEUE_EPILOG = f"""\
JOBS is a CSV file with the header mesh,prompt[,seed][,negative], or a JSON list of objects with
those keys; mesh paths are relative to the jobs file's folder. An empty prompt or negative keeps
the workflow's own text; no seed keeps its seeds.

Each job's mesh is uploaded to the server's input/3d, a copy of the workflow is patched (LoadMesh
mesh_file; nodes titled "Positive prompt"/"Negative prompt"; KSampler/SDSOptimize/HashGridTexture
seeds; ExportGLB filename_prefix flashtex/batch/<job id>) and queued on the server with the
shortest queue. The GLBs land in OUT as <mesh>_<id>.glb; OUT/manifest.json records every job, so
running the same command again skips the jobs already done and retries the failed ones.

Exit status: 0 when every job is done, 1 when some failed, 2 for bad arguments or no usable server.
Default server: {DEFAULT_URL}."""

TEXTURE_EPILOG = f"""\
Runs the workflow (default: the pack's workflows/{DEFAULT_WORKFLOW.name}) on a running ComfyUI with
this pack installed: start one in the ComfyUI folder with `python main.py --listen 127.0.0.1`.
Model files the workflow needs and the server lacks are all reported before anything is queued.
Exit status: 0 done, 1 the job failed on the server, 2 bad arguments, no server or missing files."""


def _demo(args: argparse.Namespace) -> int:
    from .demo import run_demo
    from .devices import concrete
    from .mesh import load_mesh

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


def _queue(args: argparse.Namespace) -> int:
    from .batch import run_batch

    summary = run_batch(
        args.jobs,
        args.workflow,
        args.server or [DEFAULT_URL],
        args.out,
        retries=args.retries,
        timeout=args.timeout,
        max_in_flight=args.max_in_flight,
    )
    return 1 if summary.failed else 0


def _texture(args: argparse.Namespace) -> int:
    from .batch import run_texture
    from .comfy_client import ComfyError, ServerUnreachable

    try:
        run_texture(
            args.mesh,
            args.prompt,
            args.output,
            server=args.server,
            workflow=args.workflow,
            seed=args.seed,
            negative=args.negative,
            timeout=args.timeout,
        )
    except ServerUnreachable:
        raise
    except ComfyError as exc:
        print(f"flashtex texture: failed: {exc}", file=sys.stderr)
        return 1
    return 0


def _seed(text: str) -> int:
    from .batch import MAX_SEED

    value = int(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"a seed is a whole number in 0..{MAX_SEED}")
    return value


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

    tex = sub.add_parser(
        "texture",
        help="texture one mesh through a running ComfyUI; write its GLB",
        epilog=TEXTURE_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    tex.add_argument("mesh", help=f"mesh file ({', '.join(MESH_EXTENSIONS)})")
    tex.add_argument("prompt", help="what the texture should look like")
    tex.add_argument("-o", "--output", required=True, help="GLB file to write")
    tex.add_argument("--server", default=DEFAULT_URL, help=f"ComfyUI address (default {DEFAULT_URL})")
    tex.add_argument("--workflow", help="API-format workflow (default: the bundled relightable one)")
    tex.add_argument("--seed", type=_seed, help="seed for the workflow's samplers and texture field")
    tex.add_argument("--negative", default="", help='negative prompt (node titled "Negative prompt")')
    tex.add_argument("--timeout", type=float, default=3600.0, help="seconds to wait for the job")

    q = sub.add_parser(
        "queue",
        help="texture every mesh of a jobs file (CSV/JSON) over one or more ComfyUI servers",
        epilog=QUEUE_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    q.add_argument("jobs", help="jobs file: CSV (mesh,prompt[,seed][,negative]) or a JSON list")
    q.add_argument("--workflow", required=True, help="API-format workflow (ComfyUI: Export (API))")
    q.add_argument(
        "--server", action="append", help=f"ComfyUI address; repeat for several (default {DEFAULT_URL})"
    )
    q.add_argument("--out", required=True, help="folder for the GLBs and manifest.json")
    q.add_argument("--retries", type=int, default=1, help="tries again after a failure (default 1)")
    q.add_argument("--timeout", type=float, default=3600.0, help="seconds one job may take (default 3600)")
    q.add_argument(
        "--max-in-flight", type=int, default=2, help="jobs of this run at a time per server (default 2)"
    )

    args = parser.parse_args(argv)
    run = {"demo": _demo, "texture": _texture, "queue": _queue}[args.command]
    try:
        return run(args)
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"flashtex {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"flashtex {args.command}: interrupted", file=sys.stderr)
        return 130
