"""Throughput of ``queue`` through the local client with 2 servers vs through Ray with 2 actors.

12 quick jobs (the model-free test workflow: LoadMesh -> HashGridTexture -> BakeUV 512 ->
ExportGLB, about a second a job on a CPU), run ``--repeats`` times each way with a new seed
every time (so ComfyUI's cache cannot answer). Reports medians: jobs per minute of each, the
Ray start-up (``ray.init`` + 2 workers each starting a ComfyUI, paid once per run) and Ray's
overhead per job beyond the local client's (scheduling, the mesh and GLB through the object
store), as the difference of their per-job times.

Both ways each server gets half the machine's threads (``OMP_NUM_THREADS``: Ray sets it for
its 1-CPU workers; the local servers are given the same), so neither fights the other for cores.

Runs itself inside a loopback-only network namespace (``unshare -n``, needs root) so Ray binds
nothing but 127.0.0.1.

    .venv/bin/python bench/bench_queue.py [--jobs 12] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]


def _inputs(root: Path, jobs: int, seed: int) -> Path:
    import trimesh

    (root / "meshes").mkdir(parents=True, exist_ok=True)
    rows = []
    for i in range(jobs):
        path = root / "meshes" / f"m{i}.obj"
        if not path.exists():
            (trimesh.creation.icosphere(subdivisions=2) if i % 2 else trimesh.creation.box()).export(path)
        rows.append(f"meshes/m{i}.obj,job {i},{seed * 1000 + i}\n")
    jobs_file = root / f"jobs_{seed}.csv"
    jobs_file.write_text("mesh,prompt,seed\n" + "".join(rows))
    return jobs_file


def measure(jobs: int, repeats: int) -> dict:
    import ray
    from test_batch import model_free_workflow

    from flashtex.client import ray_queue
    from flashtex.client.batch import Batch
    from flashtex.client.local import run_batch
    from flashtex.client.server import PRIVATE_ARGS, ComfyProcess

    root = Path(tempfile.mkdtemp(prefix="bench-queue-"))
    workflow = root / "workflow.json"
    workflow.write_text(json.dumps(model_free_workflow()))
    quiet = [].append
    local, ray_jobs, ray_start = [], [], []
    # Ray gives each 1-CPU worker OMP_NUM_THREADS=1; the local servers get the same share of the
    # cores, or two servers' thread pools would fight over them and the comparison would be unfair.
    threads = {"OMP_NUM_THREADS": str(max(1, (os.cpu_count() or 2) // 2))}
    servers = [ComfyProcess(base_dir=root / f"server{i}", args=PRIVATE_ARGS, env=threads) for i in range(2)]
    for s in servers:
        s.start()
    try:
        for rep in range(repeats):
            t = time.perf_counter()
            urls = [s.url for s in servers]
            summary = run_batch(_inputs(root, jobs, rep), workflow, urls, root / f"local{rep}", log=quiet)
            local.append(time.perf_counter() - t)
            assert summary.done == jobs, summary
    finally:
        for s in servers:
            s.stop()
    for rep in range(repeats):
        seed = 100 + rep
        t0 = time.perf_counter()
        ray.init(num_cpus=2, runtime_env={"env_vars": {"PYTHONPATH": str(REPO)}}, log_to_driver=False)
        batch = Batch(_inputs(root, jobs, seed), workflow, root / f"ray{rep}", retries=1, log=quiet)
        try:
            actors = ray_queue._start_workers(ray, batch, 2, None, True, 1, None, 300.0)
            t1 = time.perf_counter()
            ray_queue._dispatch(ray, batch, actors, 600.0, None)
            t2 = time.perf_counter()
        finally:
            ray.shutdown()
        assert batch.summary.done == jobs, batch.summary
        ray_start.append(t1 - t0)
        ray_jobs.append(t2 - t1)
    return {"jobs": jobs, "local_s": local, "ray_jobs_s": ray_jobs, "ray_start_s": ray_start}


def report(m: dict) -> None:
    n = m["jobs"]
    local, ray_jobs, start = (statistics.median(m[k]) for k in ("local_s", "ray_jobs_s", "ray_start_s"))
    print(f"{n} jobs, medians of {len(m['local_s'])} runs each (this machine, CPU servers):")
    print("| backend | jobs per minute | seconds |")
    print("|---|---|---|")
    print(f"| local client, 2 running servers | {60 * n / local:.1f} | {local:.1f} |")
    print(f"| Ray, 2 actors (jobs only) | {60 * n / ray_jobs:.1f} | {ray_jobs:.1f} |")
    print(f"| Ray, 2 actors (with start-up) | {60 * n / (ray_jobs + start):.1f} | {ray_jobs + start:.1f} |")
    print(f"Ray start-up (ray.init + 2 ComfyUI workers): {start:.1f} s per run")
    print(f"Ray's overhead per job beyond the local client's: {(ray_jobs - local) / n:+.2f} s "
          f"(ratio of job times Ray / local: {ray_jobs / local:.2f})")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=12)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if not args.inside:
        script = f"ip link set lo up && exec {sys.executable} {__file__} --inside --jobs {args.jobs} " + (
            f"--repeats {args.repeats}"
        )
        run = subprocess.run(["unshare", "-n", "sh", "-c", script], env=os.environ, check=False)
        sys.exit(run.returncode)
    report(measure(args.jobs, args.repeats))


if __name__ == "__main__":
    main()
