"""Independent per-event / per-anchor work of the mask steps, spread over worker processes.

The refine step's events and the propagate step's anchors are independent of each other, and
each is seconds of OpenCV work (dense flow, GrabCut) on one core: a pool of ``jobs`` processes
runs them side by side. Each worker opens the recording itself (images are read where they are
used, not shipped) and receives the step's shared inputs once, by its initializer; masks travel
back bit-packed. Results come back in the order of the inputs, so a run with one job and a run
with many give the same masks.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

BoolMap = NDArray[np.bool_]
Packed = tuple[tuple[int, int], NDArray[np.uint8]]
T = TypeVar("T")
R = TypeVar("R")

#: what a worker holds: the step's shared inputs and its own view of the recording
WORKER: dict[str, Any] = {}


def pack(mask: BoolMap) -> Packed:
    return (int(mask.shape[0]), int(mask.shape[1])), np.packbits(mask, axis=None)


def unpack(p: Packed) -> BoolMap:
    (h, w), bits = p
    return np.unpackbits(bits, count=h * w).reshape(h, w).astype(bool)


def pack_masks(masks: dict[int, BoolMap]) -> dict[int, Packed]:
    return {i: pack(m) for i, m in masks.items()}


def unpack_masks(masks: dict[int, Packed]) -> dict[int, BoolMap]:
    return {i: unpack(m) for i, m in masks.items()}


def _init(recording: str, shared: dict[str, Any], one_thread: bool = True) -> None:
    import cv2

    from training_offline.frames import LeftImages

    if one_thread:  # the pool is the parallelism: OpenCV's own threads would only contend
        cv2.setNumThreads(1)
    WORKER.clear()
    WORKER.update(shared)
    WORKER["images"] = LeftImages(Path(recording))


def jobs_for(requested: int, tasks: int) -> int:
    """How many processes: ``requested`` (0: the CPU count), never more than the tasks."""
    return max(1, min(requested or os.cpu_count() or 1, tasks))


def run_all(fn: Callable[[T], R], items: Iterable[T], recording: Path, shared: dict[str, Any],
            jobs: int) -> Iterator[R]:
    """``fn(item)`` for every item, in order, in ``jobs`` worker processes (in this process
    when ``jobs`` is 1); ``fn`` reads the shared inputs and ``WORKER["images"]``."""
    todo = list(items)
    if jobs <= 1 or len(todo) <= 1:
        _init(str(recording), shared, one_thread=False)
        try:
            for it in todo:
                yield fn(it)
        finally:
            WORKER["images"].close()
            WORKER.clear()
        return
    # fork on Linux: "spawn" re-runs the caller's main module in every worker, and a script
    # without an ``if __name__ == "__main__"`` guard then hung the pool (a worker died while
    # starting and the pool waited for it); the workers set OpenCV to one thread, so no pool
    # of the parent's is used after the fork
    ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    with ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_init,
                             initargs=(str(recording), shared)) as ex:
        yield from ex.map(fn, todo)
