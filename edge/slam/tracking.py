"""The tracking state machine: initializing -> ok <-> lost, one call per frame.

(States, settings and the result type live in :mod:`edge.slam.tracking_types`; keyframe
insertion in :mod:`edge.slam.keyframe_insertion`.)

Per frame (ORB-SLAM2's order): predict the pose with a constant-velocity model and search the
last frame's points by projection (``track_with_motion_model``); if that fails, match the
reference keyframe's points by descriptor (``track_reference_keyframe``); then search the
local map by projection and optimise the pose over every match (``track_local_map``). The last
optimisation labels every match inlier or outlier; those labels stay on the frame. A pose is
returned only when tracking succeeded. When lost, every frame tries ``relocalize``; after
``new_map_after_lost`` frames without success a new map is started (logged), from that same
frame when it can. After a relocalisation the motion model restarts from the relocalised pose
and the reference keyframe is the one sharing most points with the frame, wherever in the map
it is. Frames whose image carries no information (``blind``) are not tracked.
"""

from __future__ import annotations

import logging
from collections import Counter, deque
from itertools import chain

import numpy as np
from numpy.typing import NDArray

from edge.slam import point_motion
from edge.slam.frame import Frame
from edge.slam.geometry import interpolate_pose, orthonormalize
from edge.slam.keyframe import KeyFrame
from edge.slam.keyframe_insertion import insert_keyframe, keyframe_context
from edge.slam.keyframe_policy import keyframe_wanted, need_new_keyframe
from edge.slam.map import Map
from edge.slam.matching import (
    TH_HIGH,
    Matches,
    ProjectionQuery,
    match_brute_force,
    search_by_projection,
)
from edge.slam.optimizer import PoseObservations, PoseResult, optimize_pose
from edge.slam.point_motion import check_gap_frames
from edge.slam.relocalization import relocalize_pose
from edge.slam.tracking_types import (
    Initializer,
    KeyframeSink,
    TrackingConfig,
    TrackingState,
    TrackResult,
)
from edge.transforms import invert_T

log = logging.getLogger(__name__)

F64 = NDArray[np.float64]

#: State changes kept with their message for the run's summary; all are counted (by kind, in
#: ``Tracker.change_counts``) and logged. (A device running for days with intermittent losses
#: must not grow this list without end.)
MAX_STATE_CHANGES = 1000


def _observations(frame: Frame, kps: NDArray[np.intp], slam_map: Map) -> PoseObservations:
    rows = frame.point_rows[kps]
    return PoseObservations(
        slam_map.points.xyz[rows], frame.uv[kps], frame.u_right[kps], frame.inv_sigma2[kps]
    )


class Tracker:
    """Tracks frames against a :class:`Map`, inserting keyframes into ``mapper``."""

    def __init__(
        self,
        slam_map: Map,
        initializer: Initializer,
        mapper: KeyframeSink,
        config: TrackingConfig,
    ) -> None:
        self.map = slam_map
        self.initializer = initializer
        self.mapper = mapper
        self.config = config
        self.state = TrackingState.INITIALIZING
        self.last_frame: Frame | None = None
        self.velocity: F64 | None = None
        self.ref_kf: KeyFrame | None = None
        self.last_kf_index = -(10**9)
        self.last_reloc_index = -(10**9)
        self.lost_since: int | None = None
        #: Frames with an image seen since tracking was lost (blind frames do not count).
        self.lost_frames = 0
        self.last_T_cam_world: F64 | None = None
        #: ``(frame index, message)`` of the first :data:`MAX_STATE_CHANGES` state changes.
        self.state_changes: list[tuple[int, str]] = []
        #: Every state change by kind: initialised, lost, relocalised, new map.
        self.change_counts: Counter[str] = Counter()
        self._pending: list[Frame] = []
        #: Recent frames tracked in the current map, newest last: a keyframe's new close points
        #: are checked against the one :func:`check_gap_frames` frames back, and against the one
        #: ``point_motion.LONG_CHECK_SPAN_S`` back (``_long_gap``, 0: no second check).
        self._gap = check_gap_frames(config.fps)
        span = point_motion.LONG_CHECK_SPAN_S
        self._long_gap = check_gap_frames(config.fps, span) if span else 0
        self._recent: deque[Frame] = deque(maxlen=max(self._gap, self._long_gap) + 1)
        #: New close points of keyframes held back because they moved (see ``point_motion``).
        self.new_points_held_back = 0

    # -- public ---------------------------------------------------------------------------
    @property
    def n_state_changes(self) -> int:
        """Every state change so far (the list :attr:`state_changes` keeps only the first)."""
        return sum(self.change_counts.values())

    def track(self, frame: Frame, *, blind: str | None = None) -> TrackResult:
        """Track one frame: set its pose, matches and inlier/outlier flags; maybe a keyframe.

        ``blind`` names why the frame's image carries no information (``"black"``,
        ``"saturated"``, ``"frozen"``; see :mod:`edge.image_check`); such a frame is not
        tracked, initialised from or relocalised with, gets no pose, and does not count
        towards ``new_map_after_lost``. A black or saturated frame while tracking is a loss
        (the camera sees nothing); a frozen one (the same bytes as the previous frame) leaves
        the state as it is and the next frame is tracked from the last real one.
        """
        event: str | None = None
        kind: str | None = None
        new_kf = False
        recovered: tuple[Frame, ...] = ()
        with self.map.lock:
            before = self.state
            if blind is not None:
                frame.point_rows[:] = -1
                frame.T_cam_world = None
                if self.state is TrackingState.OK and blind != "frozen":
                    event, kind = f"tracking lost at frame {frame.index}: image {blind}", "lost"
                    self._mark_lost(frame)
            elif self.state is TrackingState.INITIALIZING:
                event, recovered = self._initialize(frame)
                kind = "initialised" if event is not None else None
            else:
                ok = False
                if self.state is TrackingState.OK:
                    ok = self.velocity is not None and self._track_with_motion_model(frame)
                    if not ok:
                        ok = self._track_reference_keyframe(frame)
                else:
                    ok = self._relocalize(frame)
                if ok:
                    ok = self._track_local_map(frame)
                if ok:
                    if self.state is TrackingState.LOST:
                        event, kind = f"relocalised at frame {frame.index}", "relocalised"
                    self.state = TrackingState.OK
                    self.lost_since = None
                    new_kf = self._maybe_insert_keyframe(frame)
                else:
                    frame.T_cam_world = None
                    if self.state is TrackingState.OK:
                        event, kind = f"tracking lost at frame {frame.index}", "lost"
                        self._mark_lost(frame)
                    self.lost_frames += 1
                    new_map = self._maybe_new_map(frame)
                    if new_map is not None:
                        # a stereo frame can start the new map itself: one announcement
                        frame.point_rows[:] = -1  # matches of a failed attempt, old map
                        frame.outlier[:] = False
                        init, recovered = self._initialize(frame)
                        event = new_map + (f"; {init}" if init is not None else "")
                        kind = "new map"
            if blind is None:
                pts = self.map.points
                frame.point_uids = np.where(
                    frame.point_rows >= 0, pts.uid[np.maximum(frame.point_rows, 0)], -1
                )
                if frame.T_cam_world is not None:
                    if self.last_frame is not None and self.last_frame.T_cam_world is not None:
                        self.velocity = orthonormalize(
                            frame.T_cam_world @ invert_T(self.last_frame.T_cam_world)
                        )
                    self.last_T_cam_world = frame.T_cam_world
                    if self.state is TrackingState.OK:
                        self._recent.append(frame)
                self.last_frame = frame
            if event is not None or self.state is not before:
                msg = event or f"{before.value} -> {self.state.value} at frame {frame.index}"
                log.info("%s", msg)
                self.change_counts[kind or "other"] += 1
                if len(self.state_changes) < MAX_STATE_CHANGES:
                    self.state_changes.append((frame.index, msg))
            n_match = int((frame.point_rows >= 0).sum())
            n_in = int(((frame.point_rows >= 0) & ~frame.outlier).sum())
            tracked = self.state is TrackingState.OK and frame.T_cam_world is not None
            return TrackResult(
                state=self.state,
                T_world_cam=invert_T(frame.T_cam_world) if tracked and frame.T_cam_world
                is not None else None,
                n_matches=n_match,
                n_inliers=n_in,
                new_keyframe=new_kf,
                map_id=self.map.map_id,
                event=event,
                recovered=recovered,
            )

    def _mark_lost(self, frame: Frame) -> None:
        """Tracking was lost at ``frame``: the motion is unknown from here on."""
        self.state = TrackingState.LOST
        self.lost_since = frame.index
        self.lost_frames = 0
        self.velocity = None
        self._recent.clear()

    # -- initialisation and new maps --------------------------------------------------------
    def _initialize(self, frame: Frame) -> tuple[str | None, tuple[Frame, ...]]:
        """Try to start the map with ``frame``; the announcement and any frames localised late."""
        kf = self.initializer.try_initialize(frame, self.map)
        if kf is None:
            if self.config.mono:
                self._pending = [*self._pending, frame][-self.config.pending_frames:]
            return None, ()
        self._after_initialization(kf, frame)
        recovered = self._localize_pending(kf)
        self.state = TrackingState.OK
        return (
            f"map {self.map.map_id} initialised at frame {frame.index} with "
            f"{self.map.points.n_alive} points"
            + (f"; {len(recovered)} earlier frames localised" if recovered else "")
        ), recovered

    def _after_initialization(self, kf: KeyFrame, frame: Frame) -> None:
        frame.T_cam_world = kf.T_cam_world.copy()
        frame.point_rows = kf.point_rows.copy() if len(kf) == len(frame) else frame.point_rows
        frame.outlier[:] = False
        self.ref_kf = kf
        self.last_kf_index = frame.index
        self.velocity = np.eye(4)
        self.mapper.insert_keyframe(kf)

    def _localize_pending(self, kf: KeyFrame) -> tuple[Frame, ...]:
        """Monocular: localise the frames seen between the two initial keyframes.

        Each is searched against the new map from a pose interpolated between the two
        keyframes, then optimised; only frames that pass the local-map threshold get a pose.
        """
        pending, self._pending = self._pending, []
        first = min(self.map.keyframes.values(), key=lambda k: k.frame_index)
        span = kf.frame_index - first.frame_index
        rows = self.map.local_point_rows(list(self.map.keyframes.values()))
        out: list[Frame] = []
        for f in pending:
            if not first.frame_index <= f.index < kf.frame_index or span <= 0:
                continue
            if f.index == first.frame_index:
                f.T_cam_world = first.T_cam_world.copy()
                f.point_rows = first.point_rows.copy()
            else:
                alpha = (f.index - first.frame_index) / span
                T0 = interpolate_pose(first.T_cam_world, kf.T_cam_world, alpha)
                f.point_rows[:] = -1
                m, _ = self._search(f, T0, rows, radius=2 * self.config.motion_radius_px,
                                    ratio=0.9, use_normals=False)
                f.point_rows[m.train] = rows[m.query]
                res = self._optimize(f, T0)
                if res.n_inliers < self.config.min_local_inliers:
                    f.T_cam_world = None
                    continue
            f.point_uids = np.where(
                f.point_rows >= 0, self.map.points.uid[np.maximum(f.point_rows, 0)], -1
            )
            out.append(f)
        return tuple(out)

    def _maybe_new_map(self, frame: Frame) -> str | None:
        if self.lost_since is None or self.lost_frames < self.config.new_map_after_lost:
            return None
        old = self.map.map_id
        self.map.reset()
        self._recent.clear()
        self.initializer.set_anchor(self.last_T_cam_world)
        self.state = TrackingState.INITIALIZING
        self.ref_kf = None
        self.velocity = None
        self.lost_since = None
        return (
            f"lost for {self.config.new_map_after_lost} frames: map {old} abandoned, "
            f"starting map {self.map.map_id}"
        )

    # -- tracking steps ---------------------------------------------------------------------
    def _search(
        self, frame: Frame, T: F64, rows: NDArray[np.int64], *, radius: float, ratio: float,
        use_normals: bool,
    ) -> tuple[Matches, NDArray[np.bool_]]:
        pts = self.map.points
        q = ProjectionQuery(
            pts.xyz[rows], pts.descriptor[rows], pts.ref_dist[rows], pts.ref_octave[rows],
            pts.normal[rows] if use_normals else None,
        )
        cam = frame.camera
        grid = frame.grid()
        return search_by_projection(
            T, q, kp_xy=frame.uv, kp_octave=frame.keypoints.octave,
            kp_desc=frame.keypoints.descriptors, kp_u_right=frame.u_right,
            available=frame.point_rows < 0,
            camera_fx_fy_cx_cy_bf=(cam.fx, cam.fy, cam.cx, cam.cy, cam.bf),
            image_size=(cam.width, cam.height), radius_px=radius, th=TH_HIGH, ratio=ratio,
            grid=grid,
        )

    def _optimize(self, frame: Frame, T0: F64, rounds: int = 4) -> PoseResult:
        kps = frame.matched()
        res = optimize_pose(T0, _observations(frame, kps, self.map), frame.camera, rounds=rounds)
        frame.T_cam_world = res.T_cam_world
        frame.outlier[:] = False
        frame.outlier[kps] = ~res.inlier
        return res

    def _live_rows(self, frame: Frame) -> NDArray[np.int64]:
        """Rows of the last frame's inlier matches that still hold the same point."""
        rows = np.where(frame.outlier, -1, frame.point_rows)
        pts = self.map.points
        safe = np.maximum(rows, 0)
        ok = (rows >= 0) & pts.alive[safe] & (pts.uid[safe] == frame.point_uids)
        return rows[ok]

    def _track_with_motion_model(self, frame: Frame) -> bool:
        last = self.last_frame
        if last is None or last.T_cam_world is None or self.velocity is None:
            return False
        T_pred = self.velocity @ last.T_cam_world
        rows = self._live_rows(last)
        radius = self.config.motion_radius_px * (2.0 if self.config.mono else 1.0)
        frame.point_rows[:] = -1
        m, _ = self._search(frame, T_pred, rows, radius=radius, ratio=0.9, use_normals=False)
        if len(m) < self.config.min_motion_matches:
            frame.point_rows[:] = -1
            m, _ = self._search(frame, T_pred, rows, radius=2 * radius, ratio=0.9,
                                use_normals=False)
        if len(m) < self.config.min_motion_matches:
            frame.point_rows[:] = -1
            return False
        frame.point_rows[m.train] = rows[m.query]
        # two rounds suffice to seed the local-map search; the final optimisation (4 rounds)
        # re-tests every match and gives the labels
        res = self._optimize(frame, T_pred, rounds=2)
        self._discard_outliers(frame)
        return res.n_inliers >= self.config.min_frame_inliers

    def _track_reference_keyframe(self, frame: Frame) -> bool:
        kf = self.ref_kf
        if kf is not None and kf.id not in self.map.keyframes and self.map.keyframes:
            kf = self.ref_kf = self.map.keyframes[max(self.map.keyframes)]  # it was culled
        if kf is None or self.last_T_cam_world is None:
            return False
        kps_kf = np.flatnonzero(kf.point_rows >= 0)
        rows = kf.point_rows[kps_kf]
        alive = self.map.points.alive[rows]
        kps_kf, rows = kps_kf[alive], rows[alive]
        m = match_brute_force(frame.keypoints.descriptors, kf.keypoints.descriptors[kps_kf],
                              th=64, ratio=0.75)
        frame.point_rows[:] = -1
        if len(m) < self.config.min_reference_matches:
            return False
        frame.point_rows[m.query] = rows[m.train]
        res = self._optimize(frame, self.last_T_cam_world)
        self._discard_outliers(frame)
        return res.n_inliers >= self.config.min_frame_inliers

    @staticmethod
    def _discard_outliers(frame: Frame) -> None:
        """Drop the matches the first optimisation rejected (as ORB-SLAM2 does).

        That optimisation starts from a prediction and its matches were searched in a wide
        window, so a rejected match is often simply wrong (a look-alike next to the predicted
        position). Its keypoint and its point both go back to the local-map search, which
        runs at the refined pose in a narrow window: it usually finds the point's own keypoint,
        and a point that really moved is matched again when it is within that window (then
        labelled outlier by the final optimisation). ORB-SLAM2 also keeps the rejected points
        out of that search; here they stay in, because the points of a moving object are the
        outlier labels the trainer needs. (BENCHMARKS.md, "Label quality": a quarter fewer
        background outlier labels on easy_*; on the object 14% fewer in mono, more in stereo.)
        """
        bad = (frame.point_rows >= 0) & frame.outlier
        frame.point_rows[bad] = -1
        frame.outlier[bad] = False

    def _relocalize(self, frame: Frame) -> bool:
        rows = np.flatnonzero(self.map.points.alive[: self.map.points.size]).astype(np.int64)
        if rows.shape[0] < 50:
            return False
        T = relocalize_pose(frame, self.map.points.xyz[rows], self.map.points.descriptor[rows])
        if T is None:
            return False
        # re-match by projection from the recovered pose, then optimise
        frame.point_rows[:] = -1
        m, _ = self._search(frame, T, rows, radius=10.0, ratio=0.9, use_normals=False)
        if len(m) < self.config.min_local_inliers_after_reloc:
            frame.point_rows[:] = -1
            return False
        frame.point_rows[m.train] = rows[m.query]
        res = self._optimize(frame, T)
        if res.n_inliers < self.config.min_local_inliers_after_reloc:
            frame.point_rows[:] = -1
            frame.outlier[:] = False
            return False
        self.last_reloc_index = frame.index
        # the motion model restarts from the relocalised pose: no motion known yet, so the
        # next frame is predicted where this one is (and falls back to the reference keyframe)
        self.velocity = np.eye(4)
        return True

    def _update_reference_keyframe(self, frame: Frame) -> None:
        """The reference keyframe becomes the keyframe sharing most inlier points with the frame.

        Every keyframe observing one of the frame's inlier points is counted (ORB-SLAM2's
        ``UpdateLocalKeyFrames``), not only those near the previous reference: after a
        relocalisation, whose matches come from anywhere in the map, the reference must be a
        keyframe of the place the frame actually sees, or the next frame's reference-keyframe
        tracking fails and tracking alternates between lost and relocalised (seen on
        bench.long_path, monocular). The reference is kept when no keyframe shares a point
        (nothing better is known). A tie goes to the newest keyframe.
        """
        obs = self.map.points.observations
        kfs = self.map.keyframes
        rows = frame.point_rows[frame.inliers()].tolist()
        # the keyframe ids of every observation of those points, gathered at C speed
        ids = np.fromiter(chain.from_iterable(map(obs.__getitem__, rows)), np.int64)
        if not ids.size:
            return
        uniq, counts = np.unique(ids, return_counts=True)
        # most shared points first; on a tie the newest keyframe (ids grow with time)
        for i in np.lexsort((-uniq, -counts)).tolist():
            best = kfs.get(int(uniq[i]))
            if best is not None:
                self.ref_kf = best
                return

    def _track_local_map(self, frame: Frame) -> bool:
        assert frame.T_cam_world is not None
        self._update_reference_keyframe(frame)
        if self.ref_kf is None or self.ref_kf.id not in self.map.keyframes:
            return False
        kfs = self.map.local_keyframes(self.ref_kf, self.config.local_keyframes)
        pts = self.map.points
        in_frame = frame.point_rows[frame.point_rows >= 0]
        rows = self.map.local_point_rows(kfs, exclude=in_frame)
        m, visible = self._search(frame, frame.T_cam_world, rows,
                                  radius=self.config.local_map_radius_px, ratio=0.8,
                                  use_normals=True)
        pts.n_visible[rows[visible]] += 1
        pts.n_visible[in_frame] += 1
        frame.point_rows[m.train] = rows[m.query]
        res = self._optimize(frame, frame.T_cam_world)
        inl = frame.inliers()
        pts.n_found[frame.point_rows[inl]] += 1
        need = (
            self.config.min_local_inliers_after_reloc
            if frame.index - self.last_reloc_index < self.config.fps
            else self.config.min_local_inliers
        )
        return res.n_inliers >= need

    # -- keyframes --------------------------------------------------------------------------
    def _earlier(self, frame: Frame, gap: int) -> Frame | None:
        """The newest frame tracked in this map at least ``gap`` frames before ``frame``."""
        for old in reversed(self._recent):
            if old.index <= frame.index - gap:
                return old
        return None

    def _maybe_insert_keyframe(self, frame: Frame) -> bool:
        if self.ref_kf is None:
            return False
        ctx = keyframe_context(
            frame, self.ref_kf, self.map, self.mapper, self.config,
            frames_since_keyframe=frame.index - self.last_kf_index,
            frames_since_relocalisation=frame.index - self.last_reloc_index,
        )
        if not need_new_keyframe(ctx):
            if not ctx.mapping_idle and keyframe_wanted(ctx):
                self.mapper.interrupt_ba()  # so that mapping can take the next one
            return False
        long_ago = self._earlier(frame, self._long_gap) if self._long_gap else None
        kf, held = insert_keyframe(frame, self.map, self.config, self._earlier(frame, self._gap),
                                   long_ago)
        self.new_points_held_back += held
        self.ref_kf = kf
        self.last_kf_index = frame.index
        self.mapper.insert_keyframe(kf)
        return True
