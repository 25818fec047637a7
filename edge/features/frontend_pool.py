"""``FrontendPool``: the feature front end of whole frames in worker *processes*.

ORB extraction and stereo matching hold the GIL for a third to a half of their time (Python glue,
OpenCV's ``KeyPoint`` objects, small numpy calls), and so does tracking. In one process the
front-end thread and tracking therefore share about one core's worth of Python, however many
cores there are. The pool sidesteps that: each worker process owns a :class:`StereoFrontend` (both
images in that process, one after the other) and takes whole frames, so frames ``k + 1``,
``k + 2`` ... are extracted in parallel while the caller tracks frame ``k``.

Per frame the caller copies the rectified images and the dynamic-pixel mask into a slot of a
shared memory file (:class:`SharedFrames`) and gets back the keypoints. The mask is computed
before the frame is sent, so the candidates on dynamic pixels are dropped before the per-level
quotas exactly as in :meth:`StereoFrontend.process`: the results equal the in-process front
end's bit for bit. Frames are submitted in order and their results are
taken in order; the pool does not reorder.

Workers are started with ``spawn`` (safe next to the caller's threads), ignore SIGINT (the
caller's own shutdown handling stops them: a Ctrl-C in a terminal reaches the whole process
group) and run numpy's BLAS in their own thread. SIGTERM keeps its default: when a worker dies,
the pool ends the others with it (a worker ignoring it would hang that), so a service manager
should send SIGTERM to the main process only (systemd: ``KillMode=mixed``). A worker that dies
is one clear :class:`FrontendPoolError`, not a hang.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
import signal
import tempfile
import time
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import numpy as np

from edge.errors import EdgeError
from edge.features import stereo_match
from edge.features.frontend import StereoFrontend
from edge.features.orb import OrbConfig
from edge.features.orb import warm_up as warm_up_orb
from edge.features.stereo_match import StereoMatchConfig
from edge.features.types import Keypoints, StereoKeypoints
from edge.native_tuning import keep_freed_memory, limit_blas_threads, usable_cores
from edge.types import BoolMask, GrayImage, RectifiedCamera

#: Seconds to wait for the workers to start (imports of numpy and OpenCV in a fresh interpreter).
START_TIMEOUT_S = 60.0
#: Seconds :meth:`FrontendPool.submit` waits for a free frame slot (a frame takes milliseconds:
#: this only ends a caller that never collects its results).
SLOT_TIMEOUT_S = 30.0


def auto_frontend_processes() -> int:
    """Front-end processes for the cores this process may use (its affinity, capped by a
    cgroup CPU quota: :func:`edge.native_tuning.usable_cores`): none on one core (threads do
    as well), 2 on two or three (measured on 2 cores: 2 beat 1 and 3, BENCHMARKS.md), 3 from
    four cores on (tracking, in the caller, then keeps up with three extracting processes)."""
    cores = usable_cores()
    if cores < 2:
        return 0
    return 2 if cores < 4 else 3


class FrontendPoolError(EdgeError, RuntimeError):
    """A front-end worker process failed or could not be started (the CLI: one error line)."""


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


# -- the frames between the processes ---------------------------------------------------------
class SharedFrames:
    """``slots`` frames (left, right, mask as uint8 ``(h, w)`` each) in one memory-mapped file.

    The caller copies a frame into a free slot and sends only the slot's number; the workers map
    the same file and read the images where they lie (pickling two 1280x720 images through
    the pool's pipe cost about 5 ms of the caller's CPU per frame, the copy costs 0.3). The file
    lives in ``/dev/shm`` (memory) where there is one; :meth:`unlink` removes its name once
    every process has mapped it, so nothing is left behind even when the caller is killed.
    """

    def __init__(self, slots: int, height: int, width: int, path: str | None = None) -> None:
        self.slots = slots
        if path is None:
            folder = "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()
            fd, path = tempfile.mkstemp(prefix="edge-frames-", dir=folder)
            try:
                os.ftruncate(fd, slots * 3 * height * width)
            finally:
                os.close(fd)
            self.owner = True
        else:
            self.owner = False
        self.path: str | None = path
        # the workers only read what the caller wrote
        self.array = np.memmap(path, np.uint8, "r+" if self.owner else "r",
                               shape=(slots, 3, height, width))

    def unlink(self) -> None:
        """Remove the file's name (the mapping stays valid); idempotent."""
        if self.owner and self.path is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
            self.path = None


# -- the worker side ---------------------------------------------------------------------------
class _Worker:
    """What a worker process holds between frames (set by its initializer)."""

    frontend: StereoFrontend | None = None
    frames: SharedFrames | None = None


def _start_worker(camera: RectifiedCamera, orb: OrbConfig, stereo: StereoMatchConfig,
                  frames: tuple[str, int]) -> None:
    # Ctrl-C in a terminal reaches the whole process group: the caller's own handling stops us.
    # SIGTERM keeps its default: the pool ends its workers with it when one of them died.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    limit_blas_threads(1)
    keep_freed_memory()
    _Worker.frames = SharedFrames(frames[1], camera.height, camera.width, frames[0])
    _Worker.frontend = StereoFrontend(camera, orb, stereo, parallel=False)


def _ready() -> int:
    time.sleep(0.02)  # long enough for the other workers to take the other calls
    return os.getpid()


def _extract(slot: int, mono: bool, masked: bool) -> PoolResult:
    frontend, frames = _Worker.frontend, _Worker.frames
    assert frontend is not None and frames is not None, "front-end worker not started"
    left, right, mask = frames.array[slot]
    exclude = mask.view(np.bool_) if masked else None
    if mono:
        t0 = time.perf_counter()
        kps, _ = frontend.process_mono(left, exclude)
        return PoolResult(None, kps, (time.perf_counter() - t0) * 1e3, 0.0)
    fr = frontend.process(left, right, exclude)
    return PoolResult(fr.stereo, None, fr.timings.extract_ms, fr.timings.match_ms)


# -- the caller side ---------------------------------------------------------------------------
@dataclass
class PoolTicket:
    """A submitted frame: its result comes from :meth:`FrontendPool.result`."""

    future: Future[PoolResult]
    slot: int


class FrontendPool:
    """``workers`` front-end processes; :meth:`submit` a frame, :meth:`result` its features.

    The workers are started (and waited for) in the constructor, so the first frame does not
    pay for their imports. Up to ``slots`` frames (default ``2 * workers + 2``) may be
    submitted and not yet collected; :meth:`submit` waits for a slot beyond that. Every ticket
    must be collected (:meth:`result`) or dropped (:meth:`discard`). Call :meth:`close` (or use
    ``with``) to stop the workers.
    """

    def __init__(
        self,
        camera: RectifiedCamera,
        workers: int,
        orb: OrbConfig | None = None,
        stereo: StereoMatchConfig | None = None,
        slots: int | None = None,
    ) -> None:
        if workers < 1:
            raise ValueError(f"a front-end pool needs at least 1 worker, got {workers}")
        self.workers = workers
        self.camera = camera
        n_slots = slots if slots is not None else 2 * workers + 2
        warm_up_orb()  # compiled here once (a first run), then loaded by every worker
        stereo_match.warm_up()
        self._frames = SharedFrames(n_slots, camera.height, camera.width)
        assert self._frames.path is not None
        self._free: queue.Queue[int] = queue.Queue()
        for i in range(n_slots):
            self._free.put(i)
        self._pool: ProcessPoolExecutor | None = ProcessPoolExecutor(
            workers, mp_context=mp.get_context("spawn"), initializer=_start_worker,
            initargs=(camera, orb or OrbConfig(), stereo or StereoMatchConfig(),
                      (self._frames.path, n_slots)),
        )
        try:
            self._wait_for_workers()
        except BaseException as exc:
            self.close()
            raise FrontendPoolError(f"front-end worker processes did not start: {exc}") from exc
        finally:
            self._frames.unlink()

    def _wait_for_workers(self) -> None:
        """Until every worker has answered once (its initializer ran: the frames are mapped)."""
        assert self._pool is not None
        seen: set[int] = set()
        deadline = time.monotonic() + START_TIMEOUT_S
        while len(seen) < self.workers:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"{len(seen)} of {self.workers} started in "
                                   f"{START_TIMEOUT_S:.0f} s")
            calls = [self._pool.submit(_ready) for _ in range(self.workers)]
            seen.update(f.result(timeout=left) for f in calls)

    def submit(
        self, left: GrayImage, right: GrayImage | None, exclude: BoolMask | None = None
    ) -> PoolTicket:
        """Queue one rectified frame (``right`` None: monocular); ``exclude`` marks the left
        image's dynamic pixels (True = drop keypoints there). The images are copied: the
        caller may reuse its arrays at once."""
        if self._pool is None:
            raise FrontendPoolError("the front-end pool is closed")
        shape = (self.camera.height, self.camera.width)
        for name, img in (("left", left), ("right", right), ("mask", exclude)):
            if img is not None and img.shape != shape:
                raise ValueError(f"{name} image is {img.shape}, the pool's camera {shape}")
        try:
            slot = self._free.get(timeout=SLOT_TIMEOUT_S)
        except queue.Empty:
            raise FrontendPoolError(
                f"no free frame slot in {SLOT_TIMEOUT_S:.0f} s: all {self._frames.slots} hold "
                "frames whose results were never collected") from None
        dst = self._frames.array[slot]
        dst[0] = left
        if right is not None:
            dst[1] = right
        if exclude is not None:
            dst[2] = exclude
        try:
            fut = self._pool.submit(_extract, slot, right is None, exclude is not None)
        except BrokenProcessPool as exc:
            self._free.put(slot)
            raise FrontendPoolError("a front-end worker process died") from exc
        return PoolTicket(fut, slot)

    def result(self, ticket: PoolTicket) -> PoolResult:
        """The features of a submitted frame; a dead worker is :class:`FrontendPoolError`."""
        try:
            return ticket.future.result()
        except BrokenProcessPool as exc:
            raise FrontendPoolError(
                "a front-end worker process died (killed, or out of memory?)") from exc
        finally:
            self._free.put(ticket.slot)

    def discard(self, ticket: PoolTicket) -> None:
        """Drop a submitted frame whose result is not wanted (its slot becomes free)."""
        if not ticket.future.cancel():
            with contextlib.suppress(Exception):
                ticket.future.result()
        self._free.put(ticket.slot)

    def close(self) -> None:
        """Stop the workers, dropping frames not yet started (idempotent)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._frames.unlink()

    def __enter__(self) -> FrontendPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
