"""``FrontendPool``: the feature front end of whole frames in worker *processes*.

ORB extraction and stereo matching hold the GIL for a third to a half of their time (Python glue,
OpenCV's ``KeyPoint`` objects, small numpy calls), and so does tracking. In one process the
front-end thread and tracking therefore share about one core's worth of Python, however many
cores there are. The pool sidesteps that: each worker process owns a :class:`StereoFrontend` (both
images in that process, one after the other) and takes whole frames, so frames ``k + 1``,
``k + 2`` ... are extracted in parallel while the caller tracks frame ``k``.

Per frame the caller sends the rectified images and the dynamic-pixel mask (computed before the
frame is sent, so the candidates on dynamic pixels are dropped before the per-level quotas
exactly as in :meth:`StereoFrontend.process`) and gets back the keypoints: the results equal
the in-process front end's bit for bit. Frames are submitted in order and their results are
taken in order; the pool does not reorder.

Workers are started with ``spawn`` (safe next to the caller's threads), ignore SIGINT and
SIGTERM (the caller's own shutdown handling stops them: a Ctrl-C in a terminal reaches the whole
process group) and run numpy's BLAS in their own thread. A worker that dies is one clear
:class:`FrontendPoolError`, not a hang.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

from edge.features.frontend import StereoFrontend
from edge.features.orb import OrbConfig
from edge.features.stereo_match import StereoMatchConfig
from edge.features.types import Keypoints, StereoKeypoints
from edge.types import BoolMask, GrayImage, RectifiedCamera

#: Seconds to wait for the workers to start (imports of numpy and OpenCV in a fresh interpreter).
START_TIMEOUT_S = 60.0


def auto_frontend_processes() -> int:
    """Front-end processes for the cores this process may use: none on one core (threads do
    as well), 2 on two or three (measured on 2 cores: 2 beat 1 and 3, BENCHMARKS.md), 3 from
    four cores on (tracking, in the caller, then keeps up with three extracting processes)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    if cores < 2:
        return 0
    return 2 if cores < 4 else 3


class FrontendPoolError(RuntimeError):
    """A front-end worker process failed or could not be started."""


@dataclass(frozen=True)
class PoolResult:
    """One frame's features from a worker and what they cost there.

    ``stereo`` is set for a stereo frame, ``mono`` for a monocular one. ``extract_ms`` (both
    images, one after the other) and ``match_ms`` are the worker's wall-clock milliseconds.
    """

    stereo: StereoKeypoints | None
    mono: Keypoints | None
    extract_ms: float
    match_ms: float


# -- the worker side ---------------------------------------------------------------------------
class _Worker:
    """What a worker process holds between frames (set by its initializer)."""

    frontend: StereoFrontend | None = None


def _start_worker(camera: RectifiedCamera, orb: OrbConfig, stereo: StereoMatchConfig) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    from edge.native_tuning import keep_freed_memory, limit_blas_threads

    limit_blas_threads(1)
    keep_freed_memory()
    _Worker.frontend = StereoFrontend(camera, orb, stereo, parallel=False)


def _ready() -> bool:
    return _Worker.frontend is not None


def _extract(left: GrayImage, right: GrayImage | None, exclude: BoolMask | None) -> PoolResult:
    frontend = _Worker.frontend
    assert frontend is not None, "front-end worker used before it was started"
    if right is None:
        t0 = time.perf_counter()
        kps, _ = frontend.process_mono(left, exclude)
        return PoolResult(None, kps, (time.perf_counter() - t0) * 1e3, 0.0)
    fr = frontend.process(left, right, exclude)
    return PoolResult(fr.stereo, None, fr.timings.extract_ms, fr.timings.match_ms)


# -- the caller side ---------------------------------------------------------------------------
class FrontendPool:
    """``workers`` front-end processes; :meth:`submit` a frame, ``.result()`` its features.

    The workers are started (and waited for) in the constructor, so the first frame does not
    pay for their imports. Call :meth:`close` (or use ``with``) to stop them.
    """

    def __init__(
        self,
        camera: RectifiedCamera,
        workers: int,
        orb: OrbConfig | None = None,
        stereo: StereoMatchConfig | None = None,
    ) -> None:
        if workers < 1:
            raise ValueError(f"a front-end pool needs at least 1 worker, got {workers}")
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = ProcessPoolExecutor(
            workers, mp_context=mp.get_context("spawn"), initializer=_start_worker,
            initargs=(camera, orb or OrbConfig(), stereo or StereoMatchConfig()),
        )
        try:
            # one call per worker (each blocks on the others' start-up only by chance; enough
            # calls that every process has been spawned and has imported its modules)
            warm = [self._pool.submit(_ready) for _ in range(workers)]
            for f in warm:
                f.result(timeout=START_TIMEOUT_S)
        except BaseException as exc:
            self.close()
            raise FrontendPoolError(f"front-end worker processes did not start: {exc}") from exc

    def submit(
        self, left: GrayImage, right: GrayImage | None, exclude: BoolMask | None = None
    ) -> Future[PoolResult]:
        """Queue one rectified frame (``right`` None: monocular); ``exclude`` marks the left
        image's dynamic pixels (True = drop keypoints there)."""
        if self._pool is None:
            raise FrontendPoolError("the front-end pool is closed")
        try:
            return self._pool.submit(_extract, left, right, exclude)
        except BrokenProcessPool as exc:
            raise FrontendPoolError("a front-end worker process died") from exc

    @staticmethod
    def result(fut: Future[PoolResult]) -> PoolResult:
        """The features of a submitted frame; a dead worker is :class:`FrontendPoolError`."""
        try:
            return fut.result()
        except BrokenProcessPool as exc:
            raise FrontendPoolError(
                "a front-end worker process died (killed, or out of memory?)") from exc

    def close(self) -> None:
        """Stop the workers, dropping frames not yet started (idempotent)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> FrontendPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
