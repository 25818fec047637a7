"""Keyframe insertion on the tracking side: the decision's inputs, and making the keyframe.

``keyframe_context`` gathers what :func:`~edge.slam.keyframe_policy.need_new_keyframe` looks
at; ``insert_keyframe`` turns a tracked frame into a keyframe of the map: its matches become
observations and (stereo) its nearest untracked stereo keypoints become new points, as
ORB-SLAM2's ``CreateNewKeyFrame`` does, before it is handed to local mapping. Unlike ORB-SLAM2,
a new point must first show that it did not move since a frame tracked a little earlier
(:mod:`edge.slam.point_motion`): that is how a moving object the mask missed would enter the map.
"""

from __future__ import annotations

import numpy as np

from edge.slam.frame import Frame
from edge.slam.keyframe import KeyFrame
from edge.slam.keyframe_policy import KeyframeContext
from edge.slam.map import Map
from edge.slam.point_motion import seen_elsewhere, still_since
from edge.slam.tracking_types import KeyframeSink, TrackingConfig

#: Stereo keyframes get at least this many of their nearest stereo keypoints as points.
MIN_CLOSE_POINTS = 100


def keyframe_context(
    frame: Frame, ref_kf: KeyFrame, slam_map: Map, mapper: KeyframeSink, config: TrackingConfig,
    *, frames_since_keyframe: int, frames_since_relocalisation: int,
) -> KeyframeContext:
    """The keyframe decision's view of a tracked ``frame`` (see :class:`KeyframeContext`)."""
    n_kfs = len(slam_map.keyframes)
    min_obs = 2 if n_kfs <= 2 else 3
    kf_rows = ref_kf.point_rows[ref_kf.point_rows >= 0]
    n_ref = int((slam_map.points.n_obs[kf_rows] >= min_obs).sum())
    close_m = config.close_depth_baselines * frame.camera.baseline_m
    close = np.isfinite(frame.depth_m) & (frame.depth_m > 0) & (frame.depth_m < close_m)
    tracked = (frame.point_rows >= 0) & ~frame.outlier
    return KeyframeContext(
        frames_since_keyframe=frames_since_keyframe,
        frames_since_relocalisation=frames_since_relocalisation,
        max_frames=max(1, round(config.fps)),
        min_frames=0,
        n_keyframes=n_kfs,
        n_inliers=int(tracked.sum()),
        n_ref_tracked=n_ref,
        n_tracked_close=int((close & tracked).sum()),
        n_untracked_close=int((close & ~tracked).sum()),
        mapping_idle=mapper.is_idle(),
        mapping_queue=mapper.queue_size(),
        mono=config.mono,
    )


def insert_keyframe(frame: Frame, slam_map: Map, config: TrackingConfig,
                    earlier: Frame | None = None,
                    long_ago: Frame | None = None) -> tuple[KeyFrame, int]:
    """Make ``frame`` (tracked) a keyframe of ``slam_map``; returns it (not yet queued) and the
    number of new close points held back because they moved since ``earlier`` (a tracked frame
    of the same map, a little older; None: no check) or were seen elsewhere by ``long_ago``
    (one older still; None: no second check). See :mod:`edge.slam.point_motion`."""
    kf = KeyFrame.from_frame(slam_map.new_keyframe_id(), frame)
    slam_map.add_keyframe(kf)
    kps = np.flatnonzero(kf.point_rows >= 0)
    for k, r in zip(kps.tolist(), kf.point_rows[kps].tolist(), strict=True):
        slam_map.add_observation(r, kf, k)
    held = 0
    if not config.mono:
        held = create_close_points(kf, slam_map,
                                   config.close_depth_baselines * kf.camera.baseline_m,
                                   earlier=earlier if config.check_new_point_motion else None,
                                   long_ago=long_ago if config.check_new_point_motion else None)
    return kf, held


def create_close_points(kf: KeyFrame, slam_map: Map, close_depth_m: float,
                        earlier: Frame | None = None, long_ago: Frame | None = None) -> int:
    """New points from the keyframe's stereo depth: every untracked stereo keypoint closer than
    ``close_depth_m``, and in any case the nearest ones until :data:`MIN_CLOSE_POINTS`
    keypoints (tracked or new) are covered; with ``earlier``, only those that pass
    :func:`~edge.slam.point_motion.still_since`, and with ``long_ago`` too, not those
    :func:`~edge.slam.point_motion.seen_elsewhere` says moved. Returns the number held back."""
    valid = np.flatnonzero(np.isfinite(kf.depth_m) & (kf.depth_m > 0))
    if valid.shape[0] == 0:
        return 0
    order = valid[np.argsort(kf.depth_m[valid], kind="stable")]
    count = np.arange(1, order.shape[0] + 1)
    stop = (kf.depth_m[order] > close_depth_m) & (count > MIN_CLOSE_POINTS)
    take = order[: int(np.argmax(stop)) if stop.any() else order.shape[0]]
    new = take[kf.point_rows[take] < 0]
    held = 0
    if earlier is not None and new.shape[0]:
        still = still_since(kf, new, earlier)
        if long_ago is not None:
            still &= ~seen_elsewhere(kf, new, long_ago)
        held = int(new.shape[0] - still.sum())
        new = new[still]
    if new.shape[0]:
        slam_map.create_stereo_points(kf, new)
    return held
