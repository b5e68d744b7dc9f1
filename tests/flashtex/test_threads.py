"""The CPU thread count the nodes compute with (flashtex.core.threads), on made-up cgroup files."""

import os

from flashtex.core.threads import cpu_quota, thread_count, usable_cpus


def test_a_cgroup_v2_quota_caps_the_threads(tmp_path):
    (tmp_path / "cpu.max").write_text("150000 100000\n")  # docker --cpus 1.5
    assert cpu_quota(tmp_path) == 1.5
    assert usable_cpus(tmp_path) == min(2, len(os.sched_getaffinity(0)))
    assert thread_count(16, {}, tmp_path) == min(2, len(os.sched_getaffinity(0)))


def test_a_cgroup_v1_quota_and_no_quota(tmp_path):
    (tmp_path / "cpu").mkdir()
    (tmp_path / "cpu" / "cpu.cfs_quota_us").write_text("100000")
    (tmp_path / "cpu" / "cpu.cfs_period_us").write_text("100000")
    assert cpu_quota(tmp_path) == 1.0 and thread_count(8, {}, tmp_path) == 1
    (tmp_path / "cpu.max").write_text("max 100000\n")  # v2 says: no quota
    assert cpu_quota(tmp_path) is None
    assert thread_count(1, {}, tmp_path) == 1  # never more than torch had


def test_omp_num_threads_is_the_users_choice(tmp_path):
    (tmp_path / "cpu.max").write_text("100000 100000\n")
    assert thread_count(6, {"OMP_NUM_THREADS": "6"}, tmp_path) == 6
    assert thread_count(6, {}, tmp_path) == 1
