"""Independent per-event / per-anchor work of the mask steps, spread over worker threads.

The refine step's events and the propagate step's anchors are independent of each other, and
each is seconds of OpenCV work (dense flow, GrabCut, morphology) that runs without Python's GIL:
a pool of ``jobs`` threads runs them side by side. Each worker thread opens the recording itself
(its own reader and image cache) and has its own DIS flow object; the step's shared inputs are
read-only. Results come back in the order of the inputs, and OpenCV's random generator (GrabCut's
k-means) is seeded per task, so one job and many give the same masks.

Threads, not processes: a process pool either re-ran the caller's main module in every worker
("spawn": a script without an ``if __name__ == "__main__"`` guard failed) or inherited OpenCV's
thread pool half-initialised ("fork": the workers deadlocked in the tests and in a trainer run).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, TypeVar

import cv2

T = TypeVar("T")
R = TypeVar("R")


class _Worker(threading.local):
    """What a worker thread holds: the step's shared inputs and its own view of the recording."""

    def __init__(self) -> None:
        self.data: dict[str, Any] = {}


_LOCAL = _Worker()


class _WorkerView:
    """``WORKER[key]``: the calling worker thread's inputs (``WORKER["images"]``: its reader)."""

    def __getitem__(self, key: str) -> Any:
        return _LOCAL.data[key]


WORKER = _WorkerView()


def jobs_for(requested: int, tasks: int) -> int:
    """How many workers: ``requested`` (0: the CPU count), never more than the tasks."""
    return max(1, min(requested or os.cpu_count() or 1, tasks))


def run_all(fn: Callable[[T], R], items: Iterable[T], recording: Path, shared: dict[str, Any],
            jobs: int) -> Iterator[R]:
    """``fn(item)`` for every item, in order, in ``jobs`` worker threads (in this thread when
    ``jobs`` is 1); ``fn`` reads the shared inputs and ``WORKER["images"]`` through
    :data:`WORKER`."""
    from training_offline.frames import LeftImages

    todo = list(items)
    opened: list[LeftImages] = []
    lock = threading.Lock()

    def call(k: int) -> R:
        if "images" not in _LOCAL.data:
            imgs = LeftImages(Path(recording))
            with lock:
                opened.append(imgs)
            _LOCAL.data = {**shared, "images": imgs}
        # GrabCut's k-means starts from OpenCV's per-thread random generator: seeded per task,
        # a task's result does not depend on which thread ran it, or after which other task
        cv2.setRNGSeed(k)
        return fn(todo[k])

    try:
        if jobs <= 1 or len(todo) <= 1:
            for k in range(len(todo)):
                yield call(k)
        else:
            with ThreadPoolExecutor(jobs, thread_name_prefix="mask-step") as ex:
                yield from ex.map(call, range(len(todo)))
    finally:
        _LOCAL.data = {}
        for imgs in opened:
            imgs.close()
