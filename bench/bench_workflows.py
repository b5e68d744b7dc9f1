"""Wall time of the shipped workflows that need no model file, at their defaults, through a real
ComfyUI server on this machine: what an artist waits for from Run to the GLB.

    .venv/bin/python bench/bench_workflows.py [--runs 1] [--only flashtex_reference_images]

Each run starts from a fresh server (nothing cached); the time is ComfyUI's own "Prompt executed
in" for the prompt. Prints one line per workflow (median over the runs), the pack's own timed
stages of each run from the server's log (the shadows, the part fit, the unseen fill), and the
JSON of them all. The workflows' notes quote these figures (scripts/build_workflows.py, CPU_TIMES).
Time it with nothing else running: two processes each asking torch for both cores of a 2-core
machine run several times slower than one after the other.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

from comfy_server import ComfyServer  # noqa: E402

from flashtex.core.stage_times import find_stages  # noqa: E402

MODEL_FREE = ("flashtex_reference_images", "flashtex_relight_preview")
# ComfyUI writes "12.34 seconds" under a minute and "HH:MM:SS" above.
EXECUTED = re.compile(r"Prompt executed in ([0-9.]+ seconds|[0-9]+:[0-9]{2}:[0-9]{2})")


def seconds(text: str) -> float:
    """ComfyUI's duration text in seconds: "12.34 seconds" or "00:18:47"."""
    if text.endswith("seconds"):
        return float(text.split()[0])
    h, m, s = (int(x) for x in text.split(":"))
    return 3600.0 * h + 60.0 * m + s


def run_once(name: str) -> tuple[float, list[str]]:
    graph = json.loads((REPO / "workflows" / "api" / f"{name}.json").read_text())
    server = ComfyServer(Path(tempfile.mkdtemp(prefix="flashtex-bench-")))
    server.start()
    try:
        result = server.run(graph, timeout_s=7200)
        if not result.ok:
            raise RuntimeError(f"{name}: {result.error_text()[:2000]}")
        for _ in range(20):  # the log line follows the history entry
            log = server.log_tail(400)
            found = EXECUTED.findall(log)
            if found:
                return seconds(found[-1]), [stage.line for stage in find_stages(log)]
            time.sleep(0.5)
        raise RuntimeError(f"{name}: no 'Prompt executed in' line in the server log")
    finally:
        server.stop()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--only", choices=MODEL_FREE)
    args = parser.parse_args()
    figures = {}
    for name in [args.only] if args.only else MODEL_FREE:
        runs = [run_once(name) for _ in range(args.runs)]
        times = [t for t, _ in runs]
        stages = [s for _, s in runs]
        figures[name] = {"median_s": statistics.median(times), "runs_s": times, "stages": stages}
        print(f"{name}: {statistics.median(times):.0f} s (median of {len(times)})", flush=True)
        for i, lines in enumerate(stages):
            for line in lines:
                print(f"  run {i + 1}: {line}", flush=True)
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
