"""Frozen data classes that flow through the runtime.

Conventions (see ../shared/DESIGN.md):

* Images are ``uint8`` grey, shape ``(height, width)``, C-contiguous.
* Timestamps are integer nanoseconds (``t_ns``).
* Poses carry their frames in their names: ``T_world_cam`` maps points from the camera frame into
  the world frame (4x4, float64). The camera frame is the (rectified) left camera: x right, y down,
  z forward (OpenCV).
* Stereo extrinsics: ``T_right_left`` maps points from the left camera frame into the right one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

GrayImage = NDArray[np.uint8]
BoolMask = NDArray[np.bool_]
Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole camera with radial-tangential (OpenCV) distortion.

    ``distortion`` holds ``(k1, k2, p1, p2[, k3])``; all zeros for a rectified/ideal camera.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> Matrix:
        """The 3x3 camera matrix."""
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` as OpenCV wants it."""
        return (self.width, self.height)


@dataclass(frozen=True)
class StereoCalibration:
    """Calibration of a stereo pair as the camera delivers it.

    If ``rectified`` is true the images are already row-aligned: both cameras share ``left``'s
    intrinsics, there is no distortion, and ``T_right_left`` is a pure translation ``[-b, 0, 0]``.
    ``T_body_left`` (optional) places the left camera in a body/IMU frame (EuRoC's ``T_BS``).
    """

    left: CameraIntrinsics
    right: CameraIntrinsics
    T_right_left: Matrix
    rectified: bool
    T_body_left: Matrix | None = None

    @property
    def baseline_m(self) -> float:
        """Distance between the two optical centres, metres."""
        return float(np.linalg.norm(self.T_right_left[:3, 3]))


@dataclass(frozen=True)
class RectifiedCamera:
    """The ideal stereo camera the SLAM sees after rectification.

    Both images share ``K``; a point at depth ``z`` has disparity ``fx * baseline_m / z``.
    ``R_rect_left`` rotates the raw left camera frame into the rectified one (identity when the
    input was already rectified).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    baseline_m: float
    R_rect_left: Matrix = field(default_factory=lambda: np.eye(3))

    @property
    def K(self) -> Matrix:
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    @property
    def bf(self) -> float:
        """Baseline times focal length (pixels·metres): disparity = bf / depth."""
        return self.baseline_m * self.fx


@dataclass(frozen=True)
class StereoFrame:
    """One synchronised stereo pair and what a recording knows about it.

    ``imu`` holds the IMU samples since the previous frame, shape ``(n, 7)``:
    ``t_ns, gx, gy, gz, ax, ay, az`` (rad/s, m/s²) as float64 (t_ns exact up to 2**53).
    ``gt_mask`` is the ground-truth dynamic mask of the left image (True = dynamic pixel) and
    ``gt_T_world_cam`` the ground-truth pose of the left camera, when the recording has them.
    """

    index: int
    t_ns: int
    left: GrayImage
    right: GrayImage
    imu: NDArray[np.float64] | None = None
    gt_mask: BoolMask | None = None
    gt_T_world_cam: Matrix | None = None


@dataclass(frozen=True)
class PoseStamped:
    """A tracked pose: the left camera in the world frame at ``t_ns``."""

    t_ns: int
    T_world_cam: Matrix
