"""``Rectifier``: turns raw stereo frames into the row-aligned pair the SLAM assumes.

Built once per calibration: the maps come from ``cv2.stereoRectify`` (``alpha=0``: only valid
pixels, ``CALIB_ZERO_DISPARITY``: both rectified cameras share ``cx``) and
``cv2.initUndistortRectifyMap``, or from a stored rectification (a recording's or a camera's).
A pair that is already rectified passes through untouched (no copy, no resampling).

Rectifying a frame remaps both images (bilinear), its ground-truth mask (nearest neighbour) and
rotates its ground-truth pose into the rectified left frame:
``T_world_rect = T_world_raw · [R_leftᵀ | 0]``.
"""

from __future__ import annotations

import dataclasses
import logging

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.calib.io import StereoRectification
from edge.errors import CalibrationError
from edge.transforms import make_T
from edge.types import RectifiedCamera, StereoCalibration, StereoFrame

log = logging.getLogger(__name__)


def identity_rectification(calibration: StereoCalibration) -> StereoRectification:
    """The rectification of an already rectified pair: no rotation, shared ``K``."""
    K = calibration.left.K
    P_left = np.hstack([K, np.zeros((3, 1))])
    P_right = P_left.copy()
    P_right[0, 3] = -calibration.left.fx * calibration.baseline_m
    return StereoRectification(np.eye(3), np.eye(3), P_left, P_right)


def compute_rectification(calibration: StereoCalibration) -> StereoRectification:
    """``cv2.stereoRectify`` with ``alpha=0`` and zero disparity at infinity."""
    left, right = calibration.left, calibration.right
    R = calibration.T_right_left[:3, :3]
    T = calibration.T_right_left[:3, 3].reshape(3, 1)
    R1, R2, P1, P2, *_ = cv2.stereoRectify(
        left.K, np.asarray(left.distortion, np.float64), right.K,
        np.asarray(right.distortion, np.float64), left.size, R, T,
        flags=cv2.CALIB_ZERO_DISPARITY, alpha=0.0,
    )
    return StereoRectification(np.asarray(R1, np.float64), np.asarray(R2, np.float64),
                               np.asarray(P1, np.float64), np.asarray(P2, np.float64))


class Rectifier:
    """Rectify frames of one calibration; ``camera`` describes the ideal pair it produces.

    ``rectification`` (optional) replaces the computed one, e.g. the one stored in a recording.
    Raises :class:`~edge.errors.CalibrationError` for a pair OpenCV would rectify vertically.
    """

    def __init__(self, calibration: StereoCalibration,
                 rectification: StereoRectification | None = None) -> None:
        self.calibration = calibration
        self.is_identity = calibration.rectified and rectification is None
        if self.is_identity:
            rect = identity_rectification(calibration)
        else:
            rect = rectification if rectification is not None else compute_rectification(
                calibration)
        P1, P2 = rect.P_left, rect.P_right
        if abs(P2[1, 3]) > abs(P2[0, 3]) or P2[0, 3] >= 0:
            raise CalibrationError(None, "stereo pair is not left|right (the right camera is "
                                   "not to the right of the left one after rectification)")
        self.rectification = rect
        width, height = calibration.left.size
        self.camera = RectifiedCamera(width=width, height=height, fx=float(P1[0, 0]),
                                      fy=float(P1[1, 1]), cx=float(P1[0, 2]), cy=float(P1[1, 2]),
                                      baseline_m=float(-P2[0, 3] / P2[0, 0]),
                                      R_rect_left=rect.R_left.copy())
        self._maps: list[tuple[NDArray[np.int16], NDArray[np.uint16]]] = []  # CV_16SC2 maps
        if not self.is_identity:
            for cam, R, P in ((calibration.left, rect.R_left, P1),
                              (calibration.right, rect.R_right, P2)):
                m1, m2 = cv2.initUndistortRectifyMap(cam.K, np.asarray(cam.distortion, np.float64),
                                                     R, P, cam.size, cv2.CV_16SC2)
                self._maps.append((np.asarray(m1, np.int16), np.asarray(m2, np.uint16)))
            log.debug("rectified camera: fx %.3f, cx %.3f, cy %.3f, baseline %.5f m",
                      self.camera.fx, self.camera.cx, self.camera.cy, self.camera.baseline_m)

    def rectify_images(self, left: NDArray[np.uint8], right: NDArray[np.uint8]
                       ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """Rectified ``(left, right)``, uint8 ``(height, width)``; inputs unchanged if identity."""
        if self.is_identity:
            return left, right
        (l1, l2), (r1, r2) = self._maps
        out_left = cv2.remap(left, l1, l2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        out_right = cv2.remap(right, r1, r2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        return np.asarray(out_left, np.uint8), np.asarray(out_right, np.uint8)

    def rectify_mask(self, mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """The left-image mask in the rectified left image (nearest neighbour)."""
        if self.is_identity:
            return mask
        m1, m2 = self._maps[0]
        out = cv2.remap(mask.astype(np.uint8), m1, m2, cv2.INTER_NEAREST,
                        borderMode=cv2.BORDER_CONSTANT)
        return np.asarray(out > 0)

    def rectify_pose(self, T_world_raw: NDArray[np.float64]) -> NDArray[np.float64]:
        """``T_world_rect`` from the raw left camera's pose ``T_world_raw`` (4x4)."""
        if self.is_identity:
            return T_world_raw
        return np.asarray(T_world_raw @ make_T(self.rectification.R_left.T, np.zeros(3)))

    def rectify(self, frame: StereoFrame) -> StereoFrame:
        """The frame with rectified images, mask and pose (same index, time and IMU)."""
        if self.is_identity:
            return frame
        left, right = self.rectify_images(frame.left, frame.right)
        return dataclasses.replace(
            frame, left=left, right=right,
            gt_mask=None if frame.gt_mask is None else self.rectify_mask(frame.gt_mask),
            gt_T_world_cam=None if frame.gt_T_world_cam is None
            else self.rectify_pose(frame.gt_T_world_cam),
        )
