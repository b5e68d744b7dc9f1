"""Make the README's quick-start pictures and measure the click-to-GLB time, in the real frontend.

Starts a private ComfyUI with this pack (no --disable-api-nodes, so the viewer may load the GLB's
textures), then drives headless Chromium through tests/frontend_upload.js: open the
reference-images workflow, click LoadMesh's *upload mesh*, pick a mesh, queue, wait for the GLB in
Preview3D. Writes docs/quickstart_graph.png and docs/quickstart_viewer.png and prints the time
from the click on Run to the finished prompt.

    .venv/bin/python scripts/quickstart_screenshots.py [--fast] [--mesh FILE]

--fast runs at toy sizes (seconds, for a look at the pictures); without it the workflow runs at
its shipped defaults, which is the time an artist waits.

Headless Chromium draws the frontend in software and keeps a core busy; beside it, a server whose
torch threads spread over every core waits on that one at each operation (the part fit took 432 s
at toy sizes that way, 31 s at the shipped sizes on a core of its own). So on Linux with two cores or
more the browser gets the last core and the server the others (``--no-pin``: share them all).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from flashtex.client.server import ComfyProcess  # noqa: E402

FAST = {
    "FlashTexSDSOptimizeV2": {"iterations": 20, "resolution": 128},
    "FlashTexBakeUV": {"resolution": 512},
    "FlashTexRenderTurntable": {"frames": 2, "size": 64},
    "FlashTexRenderViews": {"tile_size": 128},
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fast", action="store_true", help="toy sizes instead of the shipped defaults")
    parser.add_argument("--mesh", help="the mesh to upload (default: the sample vase, written as a GLB)")
    parser.add_argument("--no-pin", action="store_true", help="server and browser share every core")
    args = parser.parse_args()
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    pin = not args.no_pin and len(cores) >= 2
    work = Path(tempfile.mkdtemp(prefix="flashtex-quickstart-"))
    mesh = Path(args.mesh) if args.mesh else work / "vase.glb"
    if not args.mesh:
        import trimesh

        from flashtex.mesh.vase import vase_mesh

        v = vase_mesh()
        trimesh.Trimesh(v.v_pos, v.t_pos_idx, process=False).export(mesh)
    server = ComfyProcess(REPO / ".venv" / "comfyui", base_dir=work / "comfy", args=("--cpu",))
    if pin:
        os.sched_setaffinity(0, cores[:-1])  # the server inherits this; the pack sizes torch by it
    server.start()
    if pin:
        os.sched_setaffinity(0, cores)
        print(f"server on cores {cores[:-1]}, browser on core {cores[-1]}", flush=True)
    try:
        cmd = ["node", str(REPO / "tests" / "frontend_upload.js"), "--url", server.url, "--mesh", str(mesh)]
        cmd += ["--workflow", str(REPO / "workflows" / "flashtex_reference_images.json"), "--out", str(work)]
        cmd += ["--timeout", "3600"]
        if args.fast:
            cmd += ["--set", json.dumps(FAST)]
        browser = (lambda: os.sched_setaffinity(0, cores[-1:])) if pin else None
        run = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, check=False, preexec_fn=browser)
        result = json.loads(run.stdout.strip().splitlines()[-1])
        if "fatal" in result or result.get("prompt") is None:
            why = result.get("fatal", "the prompt did not finish in an hour")
            print(why, run.stderr[-2000:], file=sys.stderr)
            return 1
        shutil.copy(work / "graph_after.png", REPO / "docs" / "quickstart_graph.png")
        shutil.copy(work / "viewer_after.png", REPO / "docs" / "quickstart_viewer.png")
        print(
            json.dumps(
                {
                    "queue_to_done_s": result["queue_to_done_s"],
                    "status": result["prompt"]["status"]["status_str"],
                }
            )
        )
    finally:
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
