"""Command-line entry points.

``python -m flashtex demo -o OUT.glb``: texture the bundled sample in this process (no ComfyUI).
``python -m flashtex views MESH -o DIR``: the cameras, condition images and a sheet template of views.
``python -m flashtex texture MESH "PROMPT" -o OUT.glb``: one job through a running ComfyUI.
``python -m flashtex queue JOBS --workflow API.json --out DIR [--ray]``: many jobs over servers or Ray.
"""

from __future__ import annotations

import argparse
import os
import sys

from .client.cli import add_queue, add_texture
from .mesh.header import MESH_EXTENSIONS


def _need_library(command: str) -> None:
    """Raise a clear error when the library's packages (torch and the ``library`` extra) are missing:
    ``pip install .`` alone installs the client, which ``texture`` and ``queue`` need."""
    missing = []
    for module in ("torch", "numpy", "trimesh", "kornia", "PIL"):
        try:
            __import__(module)
        except ImportError:
            missing.append(module)
    if missing:
        raise RuntimeError(
            f"{command} runs the library, which needs {', '.join(missing)}: install torch "
            "(https://pytorch.org, the build for your GPU or CPU), then pip install 'flashtex[library]' "
            "(in a checkout: pip install '.[library]'); texture and queue need neither"
        )


def _demo(args: argparse.Namespace) -> int:
    _need_library("flashtex demo")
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


def _views(args: argparse.Namespace) -> int:
    _need_library("flashtex views")
    from .light.builtin import default_light
    from .mesh.load import load_mesh
    from .render.cameras import orbit_cameras
    from .render.view_kit import write_view_kit

    az, el = parse_views(args.views)
    mesh = load_mesh(args.mesh, up_axis=args.up_axis)
    cams = orbit_cameras(az, el, args.distance, args.fov)
    kit = write_view_kit(mesh, cams, args.output, default_light(), args.resolution)
    print(f"wrote {len(cams)} views of {mesh.name} to {kit.folder}: rig.glb, cameras.json, "
          f"{', '.join(os.path.basename(p) for p in kit.sheets.values())}")  # fmt: skip
    return 0


DEFAULT_VIEWS = "0,0; 180,0; -75,15; 75,15"  # FlashTex's reference views (azimuth, elevation)


def parse_views(text: str) -> tuple[list[float], list[float]]:
    """``"az,el; az,el; ..."`` in degrees -> (azimuths, elevations).

    >>> parse_views("0,0; 90, 15")
    ([0.0, 90.0], [0.0, 15.0])
    """
    az, el = [], []
    for part in (p for p in text.split(";") if p.strip()):
        try:
            a, e = (float(x) for x in part.split(","))
        except ValueError:
            raise ValueError(
                f"--views takes azimuth,elevation pairs in degrees separated by ';'. Got {part!r}"
            ) from None
        if not (-360 <= a <= 360 and -90 <= e <= 90):
            raise ValueError(
                f"--views: azimuth {a:g} must be in [-360, 360] and elevation {e:g} in [-90, 90]"
            )
        az.append(a)
        el.append(e)
    if not az:
        raise ValueError("--views needs at least one azimuth,elevation pair")
    return az, el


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
    views = sub.add_parser(
        "views",
        help="write the cameras (rig.glb, cameras.json), condition images and a sheet template to make "
        "reference views elsewhere",
    )
    views.add_argument("mesh", help=f"the mesh ({', '.join(MESH_EXTENSIONS)})")
    views.add_argument("-o", "--output", required=True, help="folder to write into (made if missing)")
    views.add_argument(
        "--views", default=DEFAULT_VIEWS, help=f"azimuth,elevation pairs (default {DEFAULT_VIEWS!r})"
    )
    views.add_argument("--resolution", type=int, default=512, help="pixels a view side (default 512)")
    views.add_argument(
        "--distance", type=float, default=5.0, help="camera distance, normalised units (default 5)"
    )
    views.add_argument("--fov", type=float, default=30.0, help="vertical field of view, degrees (default 30)")
    views.add_argument("--up-axis", default="+Y", help="up axis of the mesh file (default +Y)")
    views.set_defaults(run=_views)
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
