"""Stereo initialisation: the first map from one stereo frame with enough depth."""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from edge.slam.frame import Frame
from edge.slam.keyframe import KeyFrame
from edge.slam.map import Map

log = logging.getLogger(__name__)


class StereoInitializer:
    """Makes the first keyframe from the first frame with ``min_points`` stereo keypoints.

    The world frame is the camera of that frame, or ``anchor_T_cam_world`` when set (a new map
    after a loss starts at the last tracked pose so the trajectory stays in one frame).
    """

    def __init__(self, min_points: int = 500) -> None:
        self.min_points = min_points
        self.anchor_T_cam_world: NDArray[np.float64] | None = None

    def set_anchor(self, T_cam_world: NDArray[np.float64] | None) -> None:
        """Place the next map's world frame so that its first camera sits at this pose."""
        self.anchor_T_cam_world = None if T_cam_world is None else T_cam_world.copy()

    def try_initialize(self, frame: Frame, slam_map: Map) -> KeyFrame | None:
        stereo = np.flatnonzero(np.isfinite(frame.depth_m) & (frame.depth_m > 0))
        if stereo.shape[0] < self.min_points:
            log.debug("frame %d: %d stereo points, need %d to initialise", frame.index,
                      stereo.shape[0], self.min_points)
            return None
        frame.T_cam_world = (
            np.eye(4) if self.anchor_T_cam_world is None else self.anchor_T_cam_world.copy()
        )
        kf = KeyFrame.from_frame(slam_map.new_keyframe_id(), frame)
        kf.point_rows[:] = -1
        slam_map.add_keyframe(kf)
        slam_map.create_stereo_points(kf, stereo)
        return kf
