"""CPU speed, old code against new in the same run: the reference-images workflow at its defaults
on a hard-surface robot through a real ComfyUI server, and the README's demo.

    .venv/bin/python bench/bench_cpu_speed.py [--old REV] [--runs 3] [--only workflow|demo]

``--old`` (default: the commit before the CPU-speed work) is checked out as a git worktree under
``/tmp``; each run alternates old and new, so the machine's noise falls on both alike. A side's
run is a fresh server (nothing cached) with that side's pack linked in, or a fresh ``python -m
flashtex demo`` process. Phases come from the server's websocket: each node's time from its
``executing`` message to the next one, and for SDSOptimize the time to its first progress
message (set-up: shadow maps, fill pairs, the first step) and the median time a step after it.
Prints medians and new / old ratios, then the JSON of every run.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

from comfy_server import PACK_LINK_NAME, ComfyServer  # noqa: E402

OLD_DEFAULT = "54be9b5"
WORKFLOW = "flashtex_reference_images"
OPTIMIZE_NODE = "10"


def robot_glb(path: Path) -> Path:
    """A 17-part hard-surface robot (boxes and cylinders, flat faces, hard edges) as a GLB."""
    import trimesh

    def box(size, at):
        b = trimesh.creation.box(size)
        b.apply_translation(at)
        return b

    def cyl(r, h, at, axis):
        c = trimesh.creation.cylinder(r, h, sections=24)
        if axis == "x":
            c.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0]))
        c.apply_translation(at)
        return c

    parts = [
        box([0.8, 0.9, 0.5], [0, 1.2, 0]),  # torso
        box([0.5, 0.35, 0.4], [0, 1.9, 0]),  # head
        cyl(0.06, 0.25, [0.12, 2.15, 0], "y"),  # antennae
        cyl(0.06, 0.25, [-0.12, 2.15, 0], "y"),
        box([0.12, 0.08, 0.05], [0.11, 1.95, 0.22]),  # eyes
        box([0.12, 0.08, 0.05], [-0.11, 1.95, 0.22]),
        cyl(0.1, 0.3, [0, 1.65, 0], "y"),  # neck
        cyl(0.12, 0.2, [0.5, 1.5, 0], "x"),  # shoulders
        cyl(0.12, 0.2, [-0.5, 1.5, 0], "x"),
        box([0.18, 0.7, 0.18], [0.62, 1.05, 0]),  # arms
        box([0.18, 0.7, 0.18], [-0.62, 1.05, 0]),
        box([0.25, 0.2, 0.25], [0.62, 0.6, 0]),  # hands
        box([0.25, 0.2, 0.25], [-0.62, 0.6, 0]),
        box([0.22, 0.75, 0.25], [0.2, 0.37, 0]),  # legs
        box([0.22, 0.75, 0.25], [-0.2, 0.37, 0]),
        box([0.3, 0.12, 0.45], [0.2, -0.05, 0.08]),  # feet
        box([0.3, 0.12, 0.45], [-0.2, -0.05, 0.08]),
    ]
    trimesh.Scene(parts).export(path)
    return path


def git_worktree(rev: str) -> Path:
    """The old side: a detached worktree of ``rev`` (made once, reused)."""
    sha = subprocess.run(["git", "rev-parse", rev], cwd=REPO, capture_output=True, text=True, check=True)
    path = Path(tempfile.gettempdir()) / f"flashtex-old-{sha.stdout.strip()[:10]}"
    if not (path / "flashtex").is_dir():
        subprocess.run(["git", "worktree", "add", "--detach", str(path), rev], cwd=REPO, check=True)
    return path


def workflow_once(pack: Path, mesh: Path) -> dict:
    """One run of the reference-images workflow at its defaults on ``mesh``; seconds per phase."""
    graph = json.loads((pack / "workflows" / "api" / f"{WORKFLOW}.json").read_text())
    base = Path(tempfile.mkdtemp(prefix="flashtex-speed-"))
    (base / "custom_nodes").mkdir()
    (base / "custom_nodes" / PACK_LINK_NAME).symlink_to(pack, target_is_directory=True)
    server = ComfyServer(base)
    server.start()
    try:
        graph["1"]["inputs"]["mesh_file"] = server.upload(mesh)
        titles = {k: v.get("_meta", {}).get("title", v["class_type"]) for k, v in graph.items()}
        with server.events() as events:
            t0 = time.monotonic()
            status, body = server.queue(graph, client_id=events.client_id)
            if status != 200:
                raise RuntimeError(f"graph refused: {body}")
            result = server.wait(body["prompt_id"], timeout_s=7200)
            if not result.ok:
                raise RuntimeError(result.error_text()[:2000])
            events.wait_for(lambda m: m.get("type") == "execution_success", 60)
            total = time.monotonic() - t0
            stamps = [(m["_t"], m) for m in events.messages]
    finally:
        server.stop()
    phases: dict[str, float] = {}
    running, since, progress = None, None, []
    for t, m in stamps:
        kind, data = m.get("type"), m.get("data") or {}
        if kind == "progress" and data.get("node") == OPTIMIZE_NODE:
            progress.append(t)
        if kind in ("executing", "execution_success"):
            if running is not None:
                phases[titles.get(running, running)] = t - since
            running, since = (data.get("node"), t) if kind == "executing" else (None, None)
    if progress:
        start = next(
            t for t, m in stamps if m.get("type") == "executing" and m["data"].get("node") == OPTIMIZE_NODE
        )
        phases["SDSOptimize set-up + first step"] = progress[0] - start
        steps = [b - a for a, b in zip(progress, progress[1:], strict=False)]
        phases["SDSOptimize median step"] = statistics.median(steps)
    return {"total_s": total, "phases": phases}


def demo_once(pack: Path) -> dict:
    """One ``python -m flashtex demo`` in a fresh process; wall time and the optimisation's share."""
    out = Path(tempfile.mkdtemp(prefix="flashtex-demo-")) / "demo.glb"
    t0 = time.monotonic()
    run = subprocess.run(
        [sys.executable, "-m", "flashtex", "demo", "-o", str(out)], cwd=pack, capture_output=True, text=True
    )
    total = time.monotonic() - t0
    if run.returncode != 0:
        raise RuntimeError(run.stderr[-2000:])
    phases = {}
    for line in run.stdout.splitlines():
        if "optimisation" in line:  # "[flashtex] wrote ... in 80 s (optimisation 60 s)"
            phases["optimisation"] = float(line.rsplit("optimisation", 1)[1].split()[0])
    return {"total_s": total, "phases": phases}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--old", default=OLD_DEFAULT, help="the baseline revision (default %(default)s)")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--only", choices=("workflow", "demo"))
    parser.add_argument("--new-only", action="store_true", help="time only this tree (a quick look)")
    args = parser.parse_args()
    sides = {"new": REPO} if args.new_only else {"old": git_worktree(args.old), "new": REPO}
    mesh = robot_glb(Path(tempfile.mkdtemp(prefix="flashtex-robot-")) / "robot.glb")
    jobs = {"workflow": lambda pack: workflow_once(pack, mesh), "demo": demo_once}
    runs: dict = {job: {side: [] for side in sides} for job in jobs}
    for job, once in jobs.items():
        if args.only and job != args.only:
            continue
        for r in range(args.runs):
            for side, pack in sides.items():
                runs[job][side].append(once(pack))
                print(f"{job} run {r + 1} {side}: {runs[job][side][-1]['total_s']:.1f} s", flush=True)
        for side in sides:
            got = runs[job][side]
            names = list(dict.fromkeys(k for g in got for k in g["phases"]))
            print(f"{job} {side}: total median {statistics.median(g['total_s'] for g in got):.1f} s")
            for name in names:
                values = [g["phases"][name] for g in got if name in g["phases"]]
                print(f"    {name:40s} {statistics.median(values):8.2f} s")
        if "old" in sides:
            old = statistics.median(g["total_s"] for g in runs[job]["old"])
            new = statistics.median(g["total_s"] for g in runs[job]["new"])
            print(f"{job}: new / old = {new / old:.2f}")
    print(json.dumps(runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
