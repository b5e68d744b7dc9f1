"""How many CPU threads this process should compute with: the cores it may actually use.

torch sizes its thread pool by the machine's cores. In a container limited by a CPU quota
(``docker --cpus 2`` on a 16-core host) or pinned to some cores (``taskset``), that is more threads
than the process gets, and oversubscribed threads wait on each other: two servers sharing a
2-core machine with full pools each ran a batch 4x slower (docs/batch.md). An explicit
``OMP_NUM_THREADS`` (Ray's workers, the batch tools) is the user's choice and always wins.
"""

from __future__ import annotations

import math
import os
from pathlib import Path


def cpu_quota(cgroup: Path = Path("/sys/fs/cgroup")) -> float | None:
    """The CPUs the cgroup quota allows (``cpu.max`` of cgroup v2, ``cpu.cfs_quota_us`` over
    ``cpu.cfs_period_us`` of v1), or None when there is no quota or no cgroup to read.

    Example:
        >>> cpu_quota(Path("/nonexistent")) is None
        True
    """
    try:
        quota, period = (cgroup / "cpu.max").read_text().split()[:2]
        return None if quota == "max" else int(quota) / int(period)
    except (OSError, ValueError):
        pass
    try:
        quota = int((cgroup / "cpu" / "cpu.cfs_quota_us").read_text())
        period = int((cgroup / "cpu" / "cpu.cfs_period_us").read_text())
        return None if quota <= 0 or period <= 0 else quota / period
    except (OSError, ValueError):
        return None


def usable_cpus(cgroup: Path = Path("/sys/fs/cgroup")) -> int:
    """The cores this process may run on: its CPU affinity, capped by the cgroup quota (rounded
    up), at least 1."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    quota = cpu_quota(cgroup)
    if quota is not None:
        cores = min(cores, max(1, math.ceil(quota)))
    return max(1, cores)


def thread_count(current: int, environ: dict | None = None, cgroup: Path = Path("/sys/fs/cgroup")) -> int:
    """The thread count to compute with, given torch's ``current`` one: ``current`` when the user
    set ``OMP_NUM_THREADS``, else ``current`` capped at :func:`usable_cpus`."""
    environ = os.environ if environ is None else environ
    if environ.get("OMP_NUM_THREADS"):
        return current
    return max(1, min(current, usable_cpus(cgroup)))
