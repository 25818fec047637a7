"""Side-by-side stereo test streams whose content is known: frame i, left/right told apart."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.types import CameraIntrinsics, StereoCalibration

WIDTH, HEIGHT = 320, 240  # per eye


def calibration(width: int = WIDTH, height: int = HEIGHT, fx: float = 300.0) -> StereoCalibration:
    cam = CameraIntrinsics(width, height, fx, fx, width / 2, height / 2)
    T = np.eye(4)
    T[0, 3] = -0.12
    return StereoCalibration(left=cam, right=cam, T_right_left=T, rectified=True)


def left_level(i: int) -> int:
    return 40 + 6 * i


def right_level(i: int) -> int:
    return 220 - 6 * i


def sbs_frame(i: int, width: int = WIDTH, height: int = HEIGHT) -> NDArray[np.uint8]:
    """Frame i: left flat at left_level(i) with a white 32x32 square top-left; right flat at
    right_level(i) with a black square bottom-right (so a swap or an off-by-one split shows)."""
    img = np.empty((height, 2 * width), np.uint8)
    img[:, :width] = left_level(i)
    img[:, width:] = right_level(i)
    img[8:40, 8:40] = 255
    img[height - 40:height - 8, 2 * width - 40:2 * width - 8] = 0
    return img


def write_sbs_avi(path: Path, n: int, fps: float = 20.0) -> Path:
    """An MJPG AVI of n side-by-side frames, like the camera's MJPG stream."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps,
                             (2 * WIDTH, HEIGHT), isColor=False)
    assert writer.isOpened()
    for i in range(n):
        writer.write(sbs_frame(i))
    writer.release()
    return path
