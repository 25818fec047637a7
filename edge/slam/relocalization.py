"""Relocalisation: find the pose of a frame against the whole map when tracking is lost.

Without a bag-of-words vocabulary the candidates come from brute-force descriptor matching of
the frame's keypoints against every live map point, then a PnP RANSAC (OpenCV) on the matches.
"""

from __future__ import annotations

import logging

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.slam.frame import Frame
from edge.slam.matching import match_brute_force
from edge.transforms import make_T

log = logging.getLogger(__name__)

F64 = NDArray[np.float64]

#: PnP RANSAC needs at least this many inliers to propose a pose.
MIN_PNP_INLIERS: int = 30


def relocalize_pose(
    frame: Frame, points_xyz: F64, point_descriptors: NDArray[np.uint8]
) -> F64 | None:
    """A ``T_cam_world`` candidate for ``frame`` from map points ``(m, 3)``, or None.

    The caller must still verify it (projection search + pose optimisation).
    """
    m = match_brute_force(frame.keypoints.descriptors, point_descriptors, th=64, ratio=0.8)
    if len(m) < MIN_PNP_INLIERS:
        return None
    obj = points_xyz[m.train].astype(np.float64)
    img = frame.uv[m.query].astype(np.float64)
    ok, rvec, tvec, inliers = cv2.solvePnPRansac(
        obj, img, frame.camera.K, None, iterationsCount=200, reprojectionError=4.0,
        confidence=0.99, flags=cv2.SOLVEPNP_EPNP,
    )
    if not ok or inliers is None or len(inliers) < MIN_PNP_INLIERS:
        return None
    R = np.asarray(cv2.Rodrigues(rvec)[0], np.float64)
    log.debug("relocalisation candidate with %d PnP inliers", len(inliers))
    return make_T(R, np.asarray(tvec, np.float64).reshape(3))
