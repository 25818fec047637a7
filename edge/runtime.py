"""``EdgeRuntime.process(frame) -> FrameResult``: the path of one frame, step by step.

check the image (a black, saturated or frozen frame skips the front end and is not tracked,
see :mod:`edge.image_check`) -> rectify -> mask (left image, in its own thread) alongside ORB
extraction of left/right (two more threads); once the left image's FAST candidates and the mask
both exist, candidates on dynamic pixels are dropped (before the per-level quotas and
descriptors) -> stereo match -> track (pose, inlier/outlier labels; maybe a keyframe, which the
local-mapping thread takes over) -> publish -> outlier log. With front-end processes
(``RuntimeConfig.frontend_processes``, the CLI's default) the mask is computed first and the
ORB extraction and stereo matching of whole frames run in those processes, several frames at
once, while this process tracks (:mod:`edge.features.frontend_pool`). Each step is timed;
``summary`` gives the milliseconds per stage. The runtime owns the SLAM (map, tracker, mapping
thread) and the feature front end; sources, mask providers, publishers and writers come from
outside.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections import defaultdict, deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from edge.calib.rectify import Rectifier
from edge.features.frontend import StereoFrontend
from edge.features.frontend_pool import FrontendPool, PoolTicket
from edge.features.orb import OrbConfig
from edge.features.types import Keypoints
from edge.image_check import BLIND_KINDS, BlindKind, ImageCheck
from edge.mask.base import MaskProvider, NullMask
from edge.native_tuning import keep_freed_memory, limit_blas_threads
from edge.publish.base import NullPublisher, Publisher
from edge.record.outlier_log import OutlierLogWriter
from edge.slam import matching, optimizer
from edge.slam.frame import Frame
from edge.slam.local_ba import LocalBundleAdjuster
from edge.slam.local_mapping import LocalMapping, MappingConfig
from edge.slam.map import Map
from edge.slam.monocular import MonocularInitializer
from edge.slam.stereo_init import StereoInitializer
from edge.slam.tracking import Tracker
from edge.slam.tracking_types import Initializer, TrackingConfig, TrackingState
from edge.sources.prefetch import prefetched
from edge.types import BoolMask, GrayImage, StereoFrame

log = logging.getLogger(__name__)

F64 = NDArray[np.float64]


class MaskSink(Protocol):
    def write(self, t_ns: int, mask: BoolMask | None, shape: tuple[int, int]) -> Any: ...


class OverlaySink(Protocol):
    """Receives each tracked frame's left image, mask and keypoints (``--overlay``)."""

    def write(self, index: int, t_ns: int, left: GrayImage, mask: BoolMask | None,
              frame: Frame) -> Any: ...


@dataclass(frozen=True)
class RuntimeConfig:
    """Settings of the runtime; ``n_features`` None scales ORB's target with the image size."""

    mono: bool = False
    fps: float = 20.0
    n_features: int | None = None
    local_ba: bool = True
    #: stereo: a keyframe's new close points must not have moved (``edge.slam.point_motion``)
    check_new_point_motion: bool = True
    threaded_mapping: bool = True
    max_keyframes: int = 200
    #: stereo points a frame needs to start a map. A close object hides much of the static
    #: background from the right camera (and its keypoints are masked): 100 made a camera
    #: that starts in front of one wait tens of frames (BENCHMARKS.md, raw EuRoC twin)
    min_init_points: int = 50
    model_id: str = "none"
    #: Threads numpy's BLAS may use (process-wide, set when the runtime is built; None: as
    #: they are). 1: the runtime's own threads are the parallelism (:mod:`edge.native_tuning`).
    blas_threads: int | None = 1
    #: Keep freed memory in the process (glibc malloc thresholds, process-wide): no page
    #: faults for every frame's temporaries (:mod:`edge.native_tuning`).
    keep_freed_memory: bool = True
    #: Worker processes for the feature front end (ORB, stereo matching) of whole frames
    #: (:mod:`edge.features.frontend_pool`); 0: threads of this process. Same results either
    #: way; processes let tracking and extraction use more than one core's worth of Python.
    frontend_processes: int = 0


@dataclass(frozen=True)
class FrameResult:
    """What became of one input frame."""

    index: int
    t_ns: int
    state: TrackingState
    T_world_cam: F64 | None
    map_id: int
    n_keypoints: int
    n_matches: int
    n_inliers: int
    new_keyframe: bool
    timings_ms: dict[str, float]
    event: str | None = None
    #: Why the image carried no information (black, saturated, frozen); such a frame is not
    #: tracked and has no keypoints.
    blind: BlindKind | None = None
    #: Monocular: earlier frames that were localised only once the first map existed, oldest
    #: first; a trajectory writer emits them before this frame.
    recovered: tuple[FrameResult, ...] = ()


#: Frames :meth:`EdgeRuntime.process_stream` reads ahead of the front end.
READ_AHEAD = 2

#: Per-stage times kept for the medians (the means use running sums): memory stays flat.
_RECENT_TIMES = 4096


@dataclass
class _Front:
    """A frame after the front end, waiting for tracking."""

    index: int
    t_ns: int
    shape: tuple[int, int]
    mask: BoolMask | None
    #: None while a front-end process still works on it (``pending``).
    frame: Frame | None
    ms: dict[str, float]
    left: GrayImage | None = None
    blind: BlindKind | None = None
    pending: PoolTicket | None = None


#: Runs of information-free frames kept for the summary (all are counted).
_MAX_BLIND_RUNS = 100


@dataclass
class RuntimeStats:
    frames: int = 0
    tracked: int = 0
    stage_sum_ms: dict[str, float] = field(default_factory=lambda: defaultdict(float))
    #: Frames that went through each stage (information-free frames skip the front end).
    stage_n: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    stage_recent_ms: dict[str, deque[float]] = field(
        default_factory=lambda: defaultdict(lambda: deque(maxlen=_RECENT_TIMES)))
    blind: dict[str, int] = field(default_factory=lambda: dict.fromkeys(BLIND_KINDS, 0))
    #: ``[kind, first frame index, last frame index]`` of consecutive blind frames of one kind.
    blind_runs: list[list[Any]] = field(default_factory=list)

    def add(self, ms: dict[str, float]) -> None:
        for k, v in ms.items():
            self.stage_sum_ms[k] += v
            self.stage_n[k] += 1
            self.stage_recent_ms[k].append(v)

    def add_blind(self, kind: BlindKind, index: int) -> None:
        """Count an information-free frame, extending the current run when it continues it."""
        self.blind[kind] += 1
        last = self.blind_runs[-1] if self.blind_runs else None
        if last is not None and last[0] == kind and last[2] == index - 1:
            last[2] = index
        elif len(self.blind_runs) < _MAX_BLIND_RUNS:
            self.blind_runs.append([kind, index, index])


class EdgeRuntime:
    """The on-device pipeline for one camera (see the module docstring for the steps)."""

    def __init__(
        self,
        rectifier: Rectifier,
        mask_provider: MaskProvider,
        config: RuntimeConfig,
        *,
        publisher: Publisher | None = None,
        outlier_log: OutlierLogWriter | None = None,
        mask_sink: MaskSink | None = None,
        overlay: OverlaySink | None = None,
        camera_dropped: Callable[[], int] | None = None,
    ) -> None:
        """``camera_dropped``: how many frames the live camera dropped so far (the status
        message's ``dropped_frames``; :class:`edge.sources.newest.NewestFrames`); None: 0."""
        if config.blas_threads is not None:
            limit_blas_threads(config.blas_threads)
        if config.keep_freed_memory:
            keep_freed_memory()
        self.rectifier = rectifier
        self._camera_dropped = camera_dropped
        self.camera = rectifier.camera
        self.masks = mask_provider
        self.config = config
        self.publisher: Publisher = publisher or NullPublisher()
        self.outlier_log = outlier_log
        self._held: list[Frame] = []
        self.mask_sink = mask_sink
        self.overlay = overlay
        # The mask runs in its own thread, alongside ORB extraction (ONNX Runtime, cv2 and the
        # L-K flow release the GIL); "none" needs no thread.
        # With front-end processes the mask is computed before a frame is handed to one.
        self._has_mask = not isinstance(mask_provider, NullMask)
        self._mask_pool = (ThreadPoolExecutor(1, thread_name_prefix="mask")
                           if self._has_mask and config.frontend_processes == 0 else None)
        self.image_check = ImageCheck(stereo=not config.mono)
        # The feature front end: in this process (threads), or in worker processes.
        orb = OrbConfig(n_features=config.n_features)
        self.frontend: StereoFrontend | None = None
        self.pool: FrontendPool | None = None
        if config.frontend_processes > 0:
            self.pool = FrontendPool(self.camera, config.frontend_processes, orb)
        else:
            self.frontend = StereoFrontend(self.camera, orb, parallel=not config.mono)
        self.map = Map()
        self.mapping = LocalMapping(
            self.map,
            MappingConfig(mono=config.mono, local_ba=config.local_ba,
                          max_keyframes=config.max_keyframes),
            LocalBundleAdjuster(),
        )
        initializer: Initializer = (
            MonocularInitializer() if config.mono else StereoInitializer(config.min_init_points)
        )
        self.tracker = Tracker(
            self.map, initializer, self.mapping,
            TrackingConfig(mono=config.mono, fps=config.fps,
                           check_new_point_motion=config.check_new_point_motion),
        )
        # tracking's compiled kernels loaded (a first run: compiled) now, not at the first frame
        matching.warm_up()
        optimizer.warm_up()
        if config.threaded_mapping:
            self.mapping.start()
        self.stats = RuntimeStats()
        self._t_last = time.perf_counter()
        self._fps = 0.0

    # -- the steps ----------------------------------------------------------------------------
    def process(self, frame: StereoFrame) -> FrameResult:
        """Run one frame through every step; never raises for a frame that cannot be tracked."""
        return self._back(self._finish(self._front(frame)))

    def process_stream(
        self, frames: Iterable[StereoFrame], read_ahead: int = READ_AHEAD
    ) -> Iterator[FrameResult]:
        """Results of ``frames`` in order, with the front end ahead of tracking.

        Rectifying, masking, ORB extraction and stereo matching of frame ``k + 1`` run in a
        worker thread while frame ``k`` is tracked (OpenCV releases the GIL), so on two cores
        the two halves overlap. With front-end processes (``RuntimeConfig.frontend_processes``
        = n) that thread checks, rectifies and masks up to ``n + 1`` frames ahead and hands
        their extraction and matching to the processes, which work on them in parallel. With
        ``read_ahead`` > 0 (recordings), reading (decoding) runs in a third thread, up to
        ``read_ahead`` frames ahead (:func:`edge.sources.prefetch.prefetched`), and the ``read``
        stage is the time the front end waited for a frame; 0 (live cameras: no stale frames
        queued) reads in the front end's thread. Results are exactly those of :meth:`process`.
        """
        reader = prefetched(frames, read_ahead, name="read") if read_ahead > 0 else None
        it: Iterator[StereoFrame] = reader if reader is not None else iter(frames)

        def read_and_front() -> _Front | None:
            t0 = time.perf_counter()
            frame = next(it, None)
            if frame is None:
                return None
            read_ms = (time.perf_counter() - t0) * 1e3
            front = self._front(frame)
            front.ms = {"read": read_ms, **front.ms}
            return front

        depth = 1 if self.pool is None else self.pool.workers + 1
        ahead: deque[Future[_Front | None]] = deque()
        try:
            with ThreadPoolExecutor(1, thread_name_prefix="frontend") as prep:
                ahead.extend(prep.submit(read_and_front) for _ in range(depth))
                while True:
                    front = ahead.popleft().result()
                    if front is None:
                        return
                    ahead.append(prep.submit(read_and_front))
                    yield self._back(self._finish(front))
        finally:
            if reader is not None:
                reader.close()  # the worker is done with it: stop the reader thread
            self._drop_pending(ahead)

    def _drop_pending(self, ahead: deque[Future[_Front | None]]) -> None:
        """Frames read ahead and not tracked (the consumer stopped early): free their slots
        in the front-end processes."""
        for fut in ahead:
            with contextlib.suppress(Exception):
                front = fut.result()
                if front is not None and front.pending is not None and self.pool is not None:
                    self.pool.discard(front.pending)

    def _front(self, frame: StereoFrame) -> _Front:
        """check -> rectify -> (mask | extract) -> drop dynamic candidates -> stereo match.

        A frame whose image carries no information (:mod:`edge.image_check`) stops after the
        check: no rectification, no mask, no keypoints. Stages timed: ``check``; ``mask`` is the
        provider's own time in its thread, ``mask_wait`` how long extraction then waited for it
        (the wall time the mask costs the front end), ``extract`` includes that wait. With
        front-end processes the mask is computed here first and the frame is handed to a
        process: its features are collected by :meth:`_finish`.
        """
        ms: dict[str, float] = {}
        t = time.perf_counter()
        blind = self.image_check.check(frame)
        t = self._lap(ms, "check", t)
        if blind is not None:
            empty = Frame.from_mono(frame.index, frame.t_ns, Keypoints.empty(), self.camera)
            return _Front(frame.index, frame.t_ns, frame.left.shape[:2], None, empty, ms,
                          blind=blind)
        rect = self.rectifier.rectify(frame)
        t = self._lap(ms, "rectify", t)
        left = rect.left if self.overlay is not None else None
        mask: BoolMask | None = None
        if self.pool is not None:
            mask, ms["mask"] = self._timed_mask(rect) if self._has_mask else (None, 0.0)
            pending = self.pool.submit(rect.left, None if self.config.mono else rect.right, mask)
            return _Front(frame.index, frame.t_ns, rect.left.shape[:2], mask, None, ms, left,
                          pending=pending)
        fut: Future[tuple[BoolMask | None, float]] | None = None
        if self._mask_pool is not None:
            fut = self._mask_pool.submit(self._timed_mask, rect)
        else:
            ms["mask"] = 0.0

        def wait_for_mask() -> BoolMask | None:
            nonlocal mask
            assert fut is not None
            t0 = time.perf_counter()
            mask, ms["mask"] = fut.result()
            ms["mask_wait"] = (time.perf_counter() - t0) * 1e3
            return mask

        dynamic = None if fut is None else wait_for_mask
        assert self.frontend is not None  # no front-end processes: the front end is here
        if self.config.mono:
            kps, _ = self.frontend.process_mono(rect.left, dynamic)
            slam_frame = Frame.from_mono(frame.index, frame.t_ns, kps, self.camera)
            self._lap(ms, "extract", t)
        else:
            fr = self.frontend.process(rect.left, rect.right, dynamic)
            slam_frame = Frame.from_stereo(frame.index, frame.t_ns, fr.stereo, self.camera)
            ms["extract"] = fr.timings.extract_ms
            ms["match"] = fr.timings.match_ms
        if fut is not None and "mask" not in ms:  # no candidates: the extractor never asked
            wait_for_mask()
        return _Front(frame.index, frame.t_ns, rect.left.shape[:2], mask, slam_frame, ms, left)

    def _finish(self, front: _Front) -> _Front:
        """The front end's SLAM frame, waiting for its process when it went to one: stages
        ``extract`` and ``match`` are the process's own times, ``front_wait`` how long this
        thread then waited for them."""
        if front.pending is None:
            return front
        assert self.pool is not None
        t0 = time.perf_counter()
        res = self.pool.result(front.pending)
        front.ms["front_wait"] = (time.perf_counter() - t0) * 1e3
        front.ms["extract"] = res.extract_ms
        if res.stereo is not None:
            front.frame = Frame.from_stereo(front.index, front.t_ns, res.stereo, self.camera)
            front.ms["match"] = res.match_ms
        else:
            assert res.mono is not None
            front.frame = Frame.from_mono(front.index, front.t_ns, res.mono, self.camera)
        front.pending = None
        return front

    def _timed_mask(self, rect: StereoFrame) -> tuple[BoolMask | None, float]:
        t0 = time.perf_counter()
        mask = self.masks.mask_for(rect)
        return mask, (time.perf_counter() - t0) * 1e3

    def _back(self, front: _Front) -> FrameResult:
        """track -> publish (+ save mask) -> outlier log."""
        if self.mapping.error is not None:
            raise RuntimeError("local mapping thread failed") from self.mapping.error
        ms = front.ms
        slam_frame, mask = front.frame, front.mask
        assert slam_frame is not None, "_back needs a finished front end (_finish)"
        t = time.perf_counter()
        res = self.tracker.track(slam_frame, blind=front.blind)
        if front.blind is not None:
            self.stats.add_blind(front.blind, front.index)
        t = self._lap(ms, "track", t)
        self._publish(front.t_ns, res.state, res.map_id, res.T_world_cam, mask)
        if self.mask_sink is not None:
            self.mask_sink.write(front.t_ns, mask, front.shape)
        t = self._lap(ms, "publish", t)
        if self.overlay is not None and front.left is not None:
            self.overlay.write(front.index, front.t_ns, front.left, mask, slam_frame)
            t = self._lap(ms, "overlay", t)
        recovered = tuple(self._recovered_result(f, res.map_id) for f in res.recovered)
        if self.outlier_log is not None:
            self._log_in_order(slam_frame, res.state, res.map_id, res.T_world_cam,
                               res.recovered)
        self._lap(ms, "log", t)
        self.stats.frames += 1
        self.stats.tracked += int(res.T_world_cam is not None) + len(recovered)
        self.stats.add(ms)
        return FrameResult(
            index=front.index, t_ns=front.t_ns, state=res.state, T_world_cam=res.T_world_cam,
            map_id=res.map_id, n_keypoints=len(slam_frame), n_matches=res.n_matches,
            n_inliers=res.n_inliers, new_keyframe=res.new_keyframe, timings_ms=ms,
            event=res.event, blind=front.blind, recovered=recovered,
        )

    @staticmethod
    def _recovered_result(f: Frame, map_id: int) -> FrameResult:
        n_match = int((f.point_rows >= 0).sum())
        return FrameResult(
            index=f.index, t_ns=f.t_ns, state=TrackingState.OK, T_world_cam=f.T_world_cam,
            map_id=map_id, n_keypoints=len(f), n_matches=n_match,
            n_inliers=int(((f.point_rows >= 0) & ~f.outlier).sum()), new_keyframe=False,
            timings_ms={},
        )

    @staticmethod
    def _lap(ms: dict[str, float], name: str, t0: float) -> float:
        t1 = time.perf_counter()
        ms[name] = (t1 - t0) * 1e3
        return t1

    def _publish(
        self, t_ns: int, state: TrackingState, map_id: int, T: F64 | None, mask: BoolMask | None
    ) -> None:
        now = time.perf_counter()
        dt = now - self._t_last
        self._t_last = now
        if dt > 0:
            self._fps = 0.9 * self._fps + 0.1 * (1.0 / dt) if self._fps else 1.0 / dt
        self.publisher.pose(t_ns, state.value, map_id, T)
        if mask is not None:
            self.publisher.mask(t_ns, mask, self.config.model_id)
        dropped = 0 if self._camera_dropped is None else int(self._camera_dropped())
        self.publisher.status(self._fps, dropped, state.value, self.config.model_id)

    def _log_in_order(
        self, f: Frame, state: TrackingState, map_id: int, T: F64 | None,
        recovered: tuple[Frame, ...],
    ) -> None:
        """One record per frame, in input order. While a monocular map is being initialised,
        records are held back: frames localised once the map exists are then written with
        their pose and labels, the others as they were (state "initializing")."""
        late = {r.index: r for r in recovered}
        if state is TrackingState.INITIALIZING and self.config.mono:
            self._held.append(f)
            while len(self._held) > self.tracker.config.pending_frames:
                old = self._held.pop(0)
                self._log_outliers(old, TrackingState.INITIALIZING, map_id, None)
            return
        for h in self._held:
            r = late.get(h.index)
            if r is not None:
                self._log_outliers(r, TrackingState.OK, map_id, r.T_world_cam)
            else:
                self._log_outliers(h, TrackingState.INITIALIZING, map_id, None)
        self._held = []
        self._log_outliers(f, state, map_id, T)

    def _log_outliers(
        self, f: Frame, state: TrackingState, map_id: int, T: F64 | None
    ) -> None:
        assert self.outlier_log is not None
        kps = f.matched() if T is not None else np.zeros(0, np.intp)
        self.outlier_log.write(
            t_ns=f.t_ns, frame_index=f.index, map_id=map_id, state=state.value,
            n_keypoints=len(f), T_world_cam=T, xy=f.keypoints.xy[kps],
            point_id=f.point_uids[kps], octave=f.keypoints.octave[kps],
            inlier=~f.outlier[kps], stereo=np.isfinite(f.u_right[kps]),
        )

    # -- end ----------------------------------------------------------------------------------
    def close(self) -> None:
        """Finish mapping, write held-back log records, stop the worker threads (idempotent)."""
        if self.outlier_log is not None:
            for h in self._held:
                self._log_outliers(h, TrackingState.INITIALIZING, self.map.map_id, None)
        self._held = []
        self.mapping.stop()
        if self.frontend is not None:
            self.frontend.close()
        if self.pool is not None:
            self.pool.close()
        if self._mask_pool is not None:
            self._mask_pool.shutdown(wait=True)
            self._mask_pool = None

    def summary(self) -> dict[str, Any]:
        """Counts, the mean milliseconds of every stage so far and the median of the last 4096."""
        with self.map.lock:
            n_kf = len(self.map.keyframes)
            n_pts = self.map.points.n_alive
        st = self.stats
        return {
            "frames": st.frames,
            "tracked": st.tracked,
            "keyframes": n_kf,
            "map_points": n_pts,
            "map_id": self.map.map_id,
            "frontend_processes": self.config.frontend_processes,
            "stage_ms": {k: v / max(st.stage_n[k], 1) for k, v in st.stage_sum_ms.items()},
            "stage_ms_median": {k: float(np.median(v)) for k, v in st.stage_recent_ms.items()},
            "state_changes": list(self.tracker.state_changes),
            "n_state_changes": self.tracker.n_state_changes,
            "state_change_counts": dict(self.tracker.change_counts),
            "blind_frames": dict(st.blind),
            "blind_runs": [tuple(r) for r in st.blind_runs],
            "new_points_held_back": self.tracker.new_points_held_back,
            "mapping": {
                "keyframes": self.mapping.stats.keyframes,
                "ba_runs": self.mapping.stats.ba_runs,
                "ba_interrupted": self.mapping.stats.ba_interrupted,
                "keyframes_culled": self.mapping.stats.keyframes_culled,
                "keyframes_forgotten": self.mapping.stats.keyframes_forgotten,
                "ba_ms_mean": float(np.mean(self.mapping.stats.ba_ms))
                if self.mapping.stats.ba_ms else 0.0,
                "points_created": self.mapping.stats.points_created,
                "points_culled": self.mapping.stats.points_culled,
            },
        }
