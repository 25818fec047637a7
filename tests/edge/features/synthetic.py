"""Deterministic textured images and rectified stereo pairs whose answer is known exactly."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.types import RectifiedCamera


def textured(height: int, width: int, seed: int = 0, blur: float = 1.0) -> NDArray[np.uint8]:
    """Random filled rectangles and discs of random grey over mid grey, blurred by ``blur`` px.

    Corners everywhere (about one shape per 300 px²), so every region of the image has texture.
    """
    rng = np.random.default_rng(seed)
    img = np.full((height, width), 128, np.uint8)
    for _ in range(height * width // 300):
        x, y = int(rng.integers(0, width)), int(rng.integers(0, height))
        grey = int(rng.integers(0, 256))
        if rng.random() < 0.5:
            cv2.circle(img, (x, y), int(rng.integers(2, 14)), grey, -1)
        else:
            w, h = int(rng.integers(3, 25)), int(rng.integers(3, 25))
            cv2.rectangle(img, (x, y), (x + w, y + h), grey, -1)
    if blur > 0:
        return np.asarray(cv2.GaussianBlur(img, (0, 0), blur), dtype=np.uint8)
    return img


def camera(width: int = 752, height: int = 480, fx: float = 458.0) -> RectifiedCamera:
    """A rectified stereo camera with a 12 cm baseline."""
    return RectifiedCamera(width, height, fx, fx, (width - 1) / 2, (height - 1) / 2, 0.12)


def plane_pair(
    height: int, width: int, disparity: tuple[float, float, float], seed: int = 0
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """A rectified pair of a textured plane, disparity ``d(u, v) = a*u + b*v + c`` (left pixels).

    The left image is the texture; the right one is resampled (bicubic) so that the left pixel
    ``(u, v)`` appears at ``(u - d(u, v), v)``. Any plane gives a disparity affine in ``(u, v)``;
    ``a = b = 0`` is a fronto-parallel plane.
    """
    a, b, c = disparity
    margin = int(abs(c) + (abs(a) * width + abs(b) * height)) + 8
    texture = textured(height, width + margin, seed).astype(np.float32)
    left = texture[:, :width]
    ur, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    # u_r = u - (a u + b v + c)  =>  u = (u_r + b v + c) / (1 - a)
    map_x = ((ur + b * v + c) / (1.0 - a)).astype(np.float32)
    right = cv2.remap(texture, map_x, v.astype(np.float32), cv2.INTER_CUBIC)
    return (
        np.clip(np.rint(left), 0, 255).astype(np.uint8),
        np.clip(np.rint(right), 0, 255).astype(np.uint8),
    )
