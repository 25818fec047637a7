"""The local-mapping worker: a thread fed with new keyframes through a bounded queue.

For each keyframe (ORB-SLAM2's order): refresh the statistics of the points it sees and the
covisibility graph; cull recently created points that tracking rarely finds; triangulate new
points with the best covisible keyframes; when no other keyframe waits, run local bundle
adjustment over the covisible window (computed outside the map lock, written back inside;
interrupted as soon as a new keyframe is queued) and cull the redundant covisible keyframes
(:mod:`edge.slam.keyframe_culling`); last, and only as a last resort, forget the oldest
keyframes beyond ``max_keyframes`` so memory stays bounded whatever the path.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from edge.slam.keyframe import KeyFrame
from edge.slam.keyframe_culling import redundant_keyframes
from edge.slam.map import Map
from edge.slam.triangulation import triangulate_keyframes

log = logging.getLogger(__name__)

I64 = NDArray[np.int64]


@dataclass(frozen=True)
class MappingConfig:
    """Knobs of the worker."""

    mono: bool = False
    queue_size: int = 8
    triangulation_neighbours: int = 10
    min_found_ratio: float = 0.25
    local_ba: bool = True
    ba_window: int = 10
    #: Remove redundant keyframes (ORB-SLAM2's keyframe culling).
    cull_keyframes: bool = True
    #: Stereo: only keypoints closer than this many baselines count in the culling test.
    close_depth_baselines: float = 35.0
    #: The cap: beyond it the oldest keyframes outside the local window are forgotten.
    max_keyframes: int = 200


@dataclass
class MappingStats:
    """Counters for the run summary (read from other threads without the lock: approximate)."""

    keyframes: int = 0
    points_created: int = 0
    points_culled: int = 0
    ba_runs: int = 0
    ba_interrupted: int = 0
    keyframes_culled: int = 0
    keyframes_forgotten: int = 0
    ba_ms: deque[float] = field(default_factory=lambda: deque(maxlen=1024))
    keyframe_ms: deque[float] = field(default_factory=lambda: deque(maxlen=1024))


class LocalBA(Protocol):
    """Local bundle adjustment around ``kf``; returns early once ``should_stop()`` is True."""

    def __call__(
        self, slam_map: Map, kf: KeyFrame, should_stop: Callable[[], bool] | None = None
    ) -> None: ...


class LocalMapping:
    """Processes keyframes inserted by tracking; in a thread (``start``) or inline.

    ``insert_keyframe`` blocks only if ``queue_size`` keyframes already wait (tracking avoids
    that: it does not insert while 3 wait). Without ``start`` every keyframe is processed
    synchronously in ``insert_keyframe`` (deterministic, for tests and offline runs).
    """

    def __init__(self, slam_map: Map, config: MappingConfig, local_ba: LocalBA | None) -> None:
        self.map = slam_map
        self.config = config
        self.local_ba = local_ba
        self.stats = MappingStats()
        self._queue: queue.Queue[KeyFrame | None] = queue.Queue(maxsize=config.queue_size)
        self._thread: threading.Thread | None = None
        self._busy = threading.Event()
        self._ba_stopped = False
        self._stop_ba = threading.Event()
        self._recent: list[tuple[I64, I64]] = []
        self._recent_map_id = slam_map.map_id
        self.error: BaseException | None = None

    # -- thread control ------------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="local-mapping", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Process what is queued, then end the thread."""
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = None

    def _run(self) -> None:
        while True:
            kf = self._queue.get()
            if kf is None:
                return
            self._busy.set()
            try:
                self.process_keyframe(kf)
            except Exception as exc:  # a bug: keep it for the caller, stop mapping
                log.exception("local mapping failed")
                self.error = exc
                return
            finally:
                self._busy.clear()

    # -- KeyframeSink ----------------------------------------------------------------------------
    def insert_keyframe(self, kf: KeyFrame) -> None:
        if self._thread is None:
            self.process_keyframe(kf)
        else:
            self._queue.put(kf)

    def is_idle(self) -> bool:
        return self._queue.empty() and not self._busy.is_set()

    def queue_size(self) -> int:
        return self._queue.qsize()

    def interrupt_ba(self) -> None:
        """Stop the running local BA early (tracking wants a keyframe; ORB-SLAM2's
        ``InterruptBA``). No effect when none runs."""
        self._stop_ba.set()

    # -- the work ---------------------------------------------------------------------------------
    def process_keyframe(self, kf: KeyFrame) -> None:
        t0 = time.perf_counter()
        m = self.map
        with m.lock:
            if kf.id not in m.keyframes:
                return  # the map was reset since
            if m.map_id != self._recent_map_id:
                # a new map: the recent rows index the old point table
                self._recent = []
                self._recent_map_id = m.map_id
            rows = kf.point_rows[kf.point_rows >= 0]
            m.update_point_stats(rows)
            m.update_covisibility(kf)
            new_rows = rows[m.points.first_kf[rows] == kf.id]
            self._recent.append((new_rows, m.points.uid[new_rows].copy()))
            self._cull_points(kf)
            self._triangulate(kf)
            m.update_covisibility(kf)
            self.stats.keyframes += 1
        if self._queue.empty():
            if self.config.local_ba and self.local_ba is not None:
                tb = time.perf_counter()
                self._ba_stopped = False
                self._stop_ba.clear()
                self.local_ba(m, kf, self._ba_should_stop)
                self.stats.ba_runs += 1
                self.stats.ba_interrupted += int(self._ba_stopped)
                self.stats.ba_ms.append(1000 * (time.perf_counter() - tb))
            if self.config.cull_keyframes:
                with m.lock:
                    self._cull_keyframes(kf)
        with m.lock:
            self._forget_old_keyframes(kf)
        self.stats.keyframe_ms.append(1000 * (time.perf_counter() - t0))

    def _ba_should_stop(self) -> bool:
        """The local BA's stop request: a keyframe is queued (threaded mode only), or tracking
        asked (:meth:`interrupt_ba`)."""
        waits = not self._queue.empty() or self._stop_ba.is_set()
        self._ba_stopped |= waits
        return waits

    def _cull_keyframes(self, kf: KeyFrame) -> None:
        m = self.map
        if kf.id not in m.keyframes:
            return
        close_m = self.config.close_depth_baselines * kf.camera.baseline_m
        gone = redundant_keyframes(m, kf, mono=self.config.mono, close_depth_m=close_m)
        for kf_id in gone:
            m.erase_keyframe(kf_id)
        self.stats.keyframes_culled += len(gone)
        if gone:
            log.debug("keyframe culling: removed %s (redundant)", gone)

    def _cull_points(self, kf: KeyFrame) -> None:
        m = self.map
        pts = m.points
        th_obs = 2 if self.config.mono else 3
        keep: list[tuple[I64, I64]] = []
        for rows, uids in self._recent:
            same = pts.alive[rows] & (pts.uid[rows] == uids)
            rows, uids = rows[same], uids[same]
            if rows.shape[0] == 0:
                continue
            age = kf.id - pts.first_kf[rows]
            n_obs = pts.n_obs[rows]
            bad = pts.found_ratio(rows) < self.config.min_found_ratio
            bad |= (age >= 2) & (n_obs <= th_obs)
            for r in rows[bad].tolist():
                m.erase_point(r)
            self.stats.points_culled += int(bad.sum())
            if int(age.max()) < 3:
                keep.append((rows[~bad], uids[~bad]))
        self._recent = keep

    def _triangulate(self, kf: KeyFrame) -> None:
        m = self.map
        n = self.config.triangulation_neighbours * (2 if self.config.mono else 1)
        created: list[I64] = []
        for other_id in kf.best_covisible(n):
            other = m.keyframes.get(other_id)
            if other is None:
                continue
            baseline = float(np.linalg.norm(kf.center - other.center))
            if not self.config.mono and baseline < kf.camera.baseline_m:
                continue
            new = triangulate_keyframes(kf, other)
            if new.xyz.shape[0] == 0:
                continue
            rows = m.create_points(kf, new.kp1, new.xyz)
            for r, k in zip(rows.tolist(), new.kp2.tolist(), strict=True):
                m.add_observation(r, other, k)
            m.update_point_stats(rows)
            created.append(rows)
        if created:
            rows = np.concatenate(created)
            self._recent.append((rows, m.points.uid[rows].copy()))
            self.stats.points_created += int(rows.shape[0])

    def _forget_old_keyframes(self, kf: KeyFrame) -> None:
        m = self.map
        excess = len(m.keyframes) - self.config.max_keyframes
        if excess <= 0:
            return
        window = {k.id for k in m.local_keyframes(kf, self.config.ba_window)}
        for kf_id in sorted(m.keyframes)[: excess + len(window)]:
            if excess <= 0:
                break
            if kf_id not in window:
                m.erase_keyframe(kf_id)
                excess -= 1
                self.stats.keyframes_forgotten += 1
