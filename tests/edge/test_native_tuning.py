"""Native settings: numpy's BLAS in the caller's thread and freed memory kept, unless the
user chose otherwise."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from edge.native_tuning import (
    BLAS_ENV,
    MALLOC_ENV,
    keep_freed_memory,
    limit_blas_threads,
    usable_cores,
)


def _blas_threads() -> list[int]:
    return [int(p["num_threads"]) for p in threadpool_info() if p["user_api"] == "blas"]


@pytest.fixture
def no_blas_env(monkeypatch: pytest.MonkeyPatch):
    for k in BLAS_ENV:
        monkeypatch.delenv(k, raising=False)
    with threadpool_limits(limits=None):  # restores the original limits afterwards
        yield


def test_limits_every_blas_to_one_thread(no_blas_env: None) -> None:
    np.ones((64, 64)) @ np.ones((64, 64))  # BLAS loaded and used
    assert limit_blas_threads(1)
    assert _blas_threads() and all(n == 1 for n in _blas_threads())


def test_an_environment_choice_wins(no_blas_env: None, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    before = _blas_threads()
    assert not limit_blas_threads(1)
    assert _blas_threads() == before


#: A frame's temporaries: five 3 MB arrays alive at once, then freed; page faults over 20 frames.
_FRAMES = """
import resource, sys
import numpy as np
from edge.native_tuning import keep_freed_memory
if sys.argv[1] == "keep":
    assert keep_freed_memory()
def frame():
    arrays = [np.ones(3 << 17) for _ in range(5)]
    return sum(float(a[-1]) for a in arrays)
frame()
f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    frame()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
"""


def _faults(mode: str) -> int:
    env = {k: v for k, v in os.environ.items() if k not in MALLOC_ENV}
    out = subprocess.run([sys.executable, "-c", _FRAMES, mode], env=env, check=True,
                         capture_output=True, text=True)
    return int(out.stdout.strip())


def test_freed_memory_is_reused_without_page_faults() -> None:
    """glibc alone hands the freed 15 MB back and faults it in again every frame (about 20 x
    3,840 pages); with keep_freed_memory the same pages are reused."""
    assert _faults("keep") < 500
    assert _faults("default") > 20 * 1000


def test_a_malloc_environment_choice_wins(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "131072")
    assert not keep_freed_memory()


def _tree(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        f = root / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)


def test_usable_cores_follow_a_cgroup_v2_quota_along_the_path(tmp_path: Path) -> None:
    cg, proc = tmp_path / "cg", tmp_path / "cgroup"
    _tree(cg, {"cgroup.controllers": "cpu\n", "cpu.max": "max 100000\n",
               "system.slice/cpu.max": "150000 100000\n",  # a parent: 1.5 cores
               "system.slice/edge-slam.service/cpu.max": "max 100000\n"})
    proc.write_text("0::/system.slice/edge-slam.service\n")
    seen = len(os.sched_getaffinity(0))
    assert usable_cores(cg, proc) == min(seen, 2)  # 1.5 cores -> 2
    (cg / "system.slice/cpu.max").write_text("50000 100000\n")  # half a core
    assert usable_cores(cg, proc) == 1
    (cg / "system.slice/cpu.max").write_text("max 100000\n")
    assert usable_cores(cg, proc) == seen


def test_usable_cores_follow_a_cgroup_v1_quota_and_ignore_what_is_unreadable(
    tmp_path: Path,
) -> None:
    cg, proc = tmp_path / "cg", tmp_path / "cgroup"
    _tree(cg, {"cpu,cpuacct/docker/abc/cpu.cfs_quota_us": "100000\n",
               "cpu,cpuacct/docker/abc/cpu.cfs_period_us": "100000\n",
               "cpu,cpuacct/cpu.cfs_quota_us": "-1\n", "cpu,cpuacct/cpu.cfs_period_us": "100000\n"})
    proc.write_text("5:memory:/docker/abc\n4:cpu,cpuacct:/docker/abc\n")
    assert usable_cores(cg, proc) == 1
    seen = len(os.sched_getaffinity(0))
    assert usable_cores(cg, tmp_path / "missing") == seen  # no /proc file: no quota
    proc.write_text("garbage\n4:cpu,cpuacct:/elsewhere\n")  # path not mounted here: the root
    assert usable_cores(cg, proc) == seen
    (cg / "cpu,cpuacct/cpu.cfs_quota_us").write_text("not a number\n")
    assert usable_cores(cg, proc) == seen
