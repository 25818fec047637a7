"""limit_blas_threads: numpy's BLAS runs in the caller's thread unless the user chose."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from edge.native_threads import BLAS_ENV, limit_blas_threads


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
