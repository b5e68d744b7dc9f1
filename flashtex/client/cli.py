"""The ``texture`` and ``queue`` commands of ``python -m flashtex`` (parsers and handlers)."""

from __future__ import annotations

import argparse
import sys

from ..mesh.header import UPLOAD_EXTENSIONS
from .http import DEFAULT_URL
from .jobs import MAX_SEED
from .workflow import DEFAULT_WORKFLOW

ACCESS_HELP = """\
Servers behind a proxy: --header 'Name: value' (repeatable) and --token-env VAR (the variable's
value is sent as 'Authorization: Bearer <value>') go with every request and the websocket; an
https:// server gets wss:// progress, its certificate checked against the system's CAs or
--ca-bundle FILE. Header values and tokens are never printed nor written to the manifest."""

QUEUE_EPILOG = (
    f"""\
JOBS is a CSV file with the header mesh[,prompt][,seed][,negative][,reference][,cameras]
[,environment][,Node.input...], or a JSON list of objects with those keys; file paths are relative
to the jobs file's folder. reference is a sheet of the mesh's views (PNG, alpha = mask) for
LoadReferenceViews, cameras the rig they were made at (cameras.json or a glTF with cameras), and
environment an .hdr/.exr for EnvironmentLight; each is uploaded with its job. No or an
empty prompt or negative keeps the workflow's own text; no seed keeps its seeds. A column named
Node.input sets that widget for the row: the node by id, title or class (FlashTex prefix
optional), e.g. LoadMesh.up_axis or SDSOptimize.iterations; every cell is checked against the
server's /object_info before anything is queued, and an empty cell keeps the workflow's value.
A row that cannot run (missing or unreadable mesh, bad seed, a bad setting) is reported in the
summary and the manifest, and the other rows still run.

Each job's mesh (and files) is uploaded to the server's input/3d (a mesh given as an asset .zip, a glTF
with its .bin and textures or an OBJ with its .mtl, is unpacked there into one folder and its mesh
used), a copy of the workflow is patched (LoadMesh
mesh_file; nodes titled "Positive prompt"/"Negative prompt"; KSampler/SDSOptimize/HashGridTexture
seeds; ExportGLB filename_prefix flashtex/batch/<job id>) and queued on the server with the
shortest queue. The GLBs land in OUT as <mesh>_<id>.glb (--name sets the pattern);
OUT/manifest.json records every job and its files, so running the same command again skips the
jobs already done, picks up prompts an interrupted run left on a server and retries the failed
ones. A job whose input the server refuses (a junk mesh, a bad value) is not retried. --cleanup
then removes from each server what this run uploaded and the GLBs it left in output/, only those.

--ray runs the jobs on a Ray cluster instead (python -m pip install "ray>=2.40"): one actor per GPU
(without GPUs: as many as the nodes' memory holds at the workflow's estimated peak), each
starting its own ComfyUI with this pack, or, with --server, one actor per server given,
attached to it; see docs/batch.md, "Many machines (Ray)".

Exit status: 0 when every job is done, 1 when some failed or some rows were bad, 2 for bad
arguments, no usable server or refused credentials. Default server: {DEFAULT_URL}.

"""
    + ACCESS_HELP
)

TEXTURE_EPILOG = (
    f"""\
Runs the workflow (default: the pack's workflows/{DEFAULT_WORKFLOW.name}) on a running ComfyUI with
this pack installed: start one in the ComfyUI folder with `python main.py --listen 127.0.0.1`.
Model files the workflow needs and the server lacks are all reported before anything is queued.
Exit status: 0 done, 1 the job failed on the server, 2 bad arguments, no server, refused
credentials or missing files.

"""
    + ACCESS_HELP
)


def seed(text: str) -> int:
    value = int(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"a seed is a whole number in 0..{MAX_SEED}")
    return value


def add_access(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("servers behind a proxy")
    group.add_argument(
        "--header",
        action="append",
        metavar="NAME:VALUE",
        help="send this header with every request (repeatable)",
    )
    group.add_argument(
        "--token-env",
        metavar="VAR",
        help="send the token in environment variable VAR as 'Authorization: Bearer ...'",
    )
    group.add_argument(
        "--ca-bundle", metavar="FILE", help="PEM file of the CAs that sign an https:// server's certificate"
    )


def access_of(args: argparse.Namespace):
    """The :class:`~flashtex.client.http.ServerAccess` the options ask for (ValueError: bad ones)."""
    from .http import ServerAccess

    return ServerAccess.from_options(args.header, args.token_env, args.ca_bundle)


def add_texture(sub) -> None:
    tex = sub.add_parser(
        "texture",
        help="texture one mesh through a running ComfyUI; write its GLB",
        epilog=TEXTURE_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    tex.add_argument(
        "mesh", help=f"mesh file ({', '.join(UPLOAD_EXTENSIONS)}: an asset zip is unpacked on the server)"
    )
    tex.add_argument("prompt", help="what the texture should look like")
    tex.add_argument("-o", "--output", required=True, help="GLB file to write")
    tex.add_argument("--server", default=DEFAULT_URL, help=f"ComfyUI address (default {DEFAULT_URL})")
    tex.add_argument("--workflow", help="API-format workflow (default: the bundled relightable one)")
    tex.add_argument("--seed", type=seed, help="seed for the workflow's samplers and texture field")
    tex.add_argument("--negative", default="", help='negative prompt (node titled "Negative prompt")')
    tex.add_argument("--timeout", type=float, default=3600.0, help="seconds to wait for the job")
    tex.add_argument(
        "--set",
        action="append",
        dest="settings",
        metavar="NODE.INPUT=VALUE",
        help="set a widget of the workflow, e.g. LoadMesh.up_axis=+Z or SDSOptimize.iterations=200",
    )
    tex.add_argument(
        "--reference",
        metavar="SHEET",
        help="a sheet of your views (PNG, alpha = mask), into LoadReferenceViews",
    )
    tex.add_argument(
        "--cameras", metavar="RIG", help="the rig the views were made at (cameras.json or a glTF)"
    )
    tex.add_argument("--environment", metavar="HDRI", help="an .hdr/.exr light, into EnvironmentLight")
    add_access(tex)
    tex.set_defaults(run=texture)


def add_queue(sub) -> None:
    q = sub.add_parser(
        "queue",
        help="texture every mesh of a jobs file (CSV/JSON) over ComfyUI servers or a Ray cluster",
        epilog=QUEUE_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    q.add_argument(
        "jobs", help="jobs file: CSV (mesh[,prompt][,seed][,negative][,Node.input...]) or a JSON list"
    )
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
    q.add_argument(
        "--name",
        default="{stem}_{job}",
        metavar="TEMPLATE",
        help="GLB names from {stem} {row} {seed} {job} {date} (default {stem}_{job}); clashes are refused",
    )
    q.add_argument(
        "--cleanup",
        action="store_true",
        help="at the end, remove from each server what this run uploaded and the GLBs it left there",
    )
    add_access(q)
    ray = q.add_argument_group("Ray (many machines)")
    ray.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="run on Ray: a cluster's address as ray.init takes it (auto, ray://host:10001, "
        "host:6379); none starts a local cluster",
    )
    ray.add_argument(
        "--workers", type=int, help="Ray actors (default: one per GPU; without GPUs as many as memory holds)"
    )
    ray.add_argument("--comfyui", help="the ComfyUI folder on every node (default: found from the pack)")
    ray.add_argument("--cpu", action="store_true", help="the workers' ComfyUI runs on the CPU (--cpu)")
    ray.add_argument(
        "--shared-out", action="store_true", help="every node mounts --out: workers write the GLBs there"
    )
    q.set_defaults(run=queue)


def texture(args: argparse.Namespace) -> int:
    from .http import ComfyError, ServerUnreachable
    from .texture import run_texture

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
            access=access_of(args),
            settings=args.settings,
            files={"reference": args.reference, "cameras": args.cameras, "environment": args.environment},
        )
    except ServerUnreachable:
        raise
    except ComfyError as exc:
        print(f"flashtex texture: failed: {exc}", file=sys.stderr)
        return 1
    return 0


def queue(args: argparse.Namespace) -> int:
    if args.ray is not None:
        from .ray_queue import run_ray_batch

        summary = run_ray_batch(
            args.jobs,
            args.workflow,
            args.out,
            address=args.ray or None,
            workers=args.workers,
            comfyui=args.comfyui,
            cpu=args.cpu,
            shared_out=args.shared_out,
            retries=args.retries,
            timeout=args.timeout,
            urls=args.server,
            access=access_of(args),
            name=args.name,
            cleanup=args.cleanup,
        )
    else:
        from .local import run_batch

        ray_only = [f for f in ("workers", "comfyui", "cpu", "shared_out") if getattr(args, f)]
        if ray_only:
            raise ValueError(f"--{ray_only[0].replace('_', '-')} is an option of --ray")
        summary = run_batch(
            args.jobs,
            args.workflow,
            args.server or [DEFAULT_URL],
            args.out,
            retries=args.retries,
            timeout=args.timeout,
            max_in_flight=args.max_in_flight,
            access=access_of(args),
            name=args.name,
            cleanup=args.cleanup,
        )
    return 0 if summary.ok else 1
