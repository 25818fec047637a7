"""Native settings: numpy's BLAS in the caller's thread and freed memory kept, unless the
user chose otherwise."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from edge.native_tuning import BLAS_ENV, MALLOC_ENV, keep_freed_memory, limit_blas_threads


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
