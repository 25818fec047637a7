"""ORB's descriptor (rBRIEF), compiled with numba: bit for bit OpenCV's.

``cv2.ORB.compute`` costs about 2.3 us per keypoint on top of blurring the whole level (issue 10:
at 1280x720, 3000 keypoints, it was half of an image's extraction). The same descriptor here:

* the level blurred once by the separable 7x7 Gaussian (sigma 2, reflected border) with
  ``cv2.sepFilter2D`` -- the exact values OpenCV's ORB compares (its ``GaussianBlur`` on uint8 in
  fixed point differs by a grey level at about 1 % of the pixels);
* per keypoint, the 512 points of the pattern rotated by the keypoint's angle in float32 and
  rounded half to even, as OpenCV's ``computeOrbDescriptors`` does, then 256 comparisons packed
  eight to a byte, least significant bit first. Points past the level's border read its mirror
  image, as OpenCV's reflected pyramid border gives.

:data:`ORB_PAIRS` was recovered from ``cv2.ORB.compute`` by probing it with random images
(``python -m bench.orb_pattern_probe`` rebuilds and checks it); the tests compare every
descriptor with OpenCV's. (The orientation moments are compiled too, in
:mod:`edge.features.orientation`: a first kernel that read each disc row by row cost what numpy's
product does; the one kept reads the disc symmetrically through unsigned offsets, 5.8 -> 3.3 ms
per noisy 1280x720 image.)

Without numba (a platform with no wheel, or ``EDGE_NO_JIT=1``: :data:`edge.jit.AVAILABLE`) the
callers keep OpenCV's and numpy's code, which give the same output. The kernel is compiled or
loaded on first use (:func:`warm_up`: an extractor's construction, and the process that starts
front-end workers, before it starts them).
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from edge import jit
from edge.types import GrayImage

#: ORB's 256 point pairs ``x0, y0, x1, y1`` (pixels from the keypoint, ``y`` down); bit ``i`` of
#: a descriptor is ``B(x0, y0) < B(x1, y1)`` on the blurred level ``B``.
ORB_PAIRS: NDArray[np.int8] = np.array([
      8, -3,  9,  5,   4,  2,  7,-12, -11,  9, -8,  2,   7,-12, 12,-13,
      2,-13,  2, 12,   1, -7,  1,  6,  -2,-10, -2, -4, -13,-13,-11, -8,
    -13, -3,-12, -9,  10,  4, 11,  9, -13, -8, -8, -9, -11,  7, -9, 12,
      7,  7, 12,  6,  -4, -5, -3,  0, -13,  2,-12, -3,  -9,  0, -7,  5,
     12, -6, 12, -1,  -3,  6, -2, 12,  -6,-13, -4, -8,  11,-13, 12, -8,
      4,  7,  5,  1,   5, -3, 10, -3,   3, -7,  6, 12,  -8, -7, -6, -2,
     -2, 11, -1,-10, -13, 12, -8, 10,  -7,  3, -5, -3,  -4,  2, -3,  7,
    -10,-12, -6, 11,   5,-12,  6, -7,   5, -6,  7, -1,   1,  0,  4, -5,
      9, 11, 11,-13,   4,  7,  4, 12,   2, -1,  4,  4,  -4,-12, -2,  7,
     -8, -5, -7,-10,   4, 11,  9, 12,   0, -8,  1,-13, -13, -2, -8,  2,
     -3, -2, -2,  3,  -6,  9, -4, -9,   8, 12, 10,  7,   0,  9,  1,  3,
      7, -5, 11,-10, -13, -6,-11,  0,  10,  7, 12,  1,  -6, -3, -6, 12,
     10, -9, 12, -4, -13,  8, -8,-12, -13,  0, -8, -4,   3,  3,  7,  8,
      5,  7, 10, -7,  -1,  7,  1,-12,   3,-10,  5,  6,   2, -4,  3,-10,
    -13,  0,-13,  5, -13, -7,-12, 12, -13,  3,-11,  8,  -7, 12, -4,  7,
      6,-10, 12,  8,  -9, -1, -7, -6,  -2, -5,  0, 12, -12,  5, -7,  5,
      3,-10,  8,-13,  -7, -7, -4,  5,  -3, -2, -1, -7,   2,  9,  5,-11,
    -11,-13, -5,-13,  -1,  6,  0, -1,   5, -3,  5,  2,  -4,-13, -4, 12,
     -9, -6, -9,  6, -12,-10, -8, -4,  10,  2, 12, -3,   7, 12, 12, 12,
     -7,-13, -6,  5,  -4,  9, -3,  4,   7, -1, 12,  2,  -7,  6, -5,  1,
    -13, 11,-12,  5,  -3,  7, -2, -6,   7, -8, 12, -7, -13, -7,-11,-12,
      1, -3, 12, 12,   2, -6,  3,  0,  -4,  3, -2,-13,  -1,-13,  1,  9,
      7,  1,  8, -6,   1, -1,  3, 12,   9,  1, 12,  6,  -1, -9, -1,  3,
    -13,-13,-10,  5,   7,  7, 10, 12,  12, -5, 12,  9,   6,  3,  7, 11,
      5,-13,  6, 10,   2,-12,  2,  3,   3,  8,  4, -6,   2,  6, 12,-13,
      9,-12, 10,  3,  -8,  4, -7,  9, -11, 12, -4, -6,   1, 12,  2, -8,
      6, -9,  7, -4,   2,  3,  3, -2,   6,  3, 11,  0,   3, -3,  8, -8,
      7,  8,  9,  3, -11, -5, -6, -4, -10, 11, -5, 10,  -5, -8, -3, 12,
    -10,  5, -9,  0,   8, -1, 12, -6,   4, -6,  6,-11, -10, 12, -8,  7,
      4, -2,  6,  7,  -2,  0, -2, 12,  -5, -8, -5,  2,   7, -6, 10, 12,
     -9,-13, -8, -8,  -5,-13, -5, -2,   8, -8,  9,-13,  -9,-11, -9,  0,
      1, -8,  1, -2,   7, -4,  9,  1,  -2,  1, -1, -4,  11, -6, 12,-11,
    -12, -9, -6,  4,   3,  7,  7, 12,   5,  5, 10,  8,   0, -4,  2,  8,
     -9, 12, -5,-13,   0,  7,  2, 12,  -1,  2,  1,  7,   5, 11,  7, -9,
      3,  5,  6, -8, -13, -4, -8,  9,  -5,  9, -3, -3,  -4, -7, -3,-12,
      6,  5,  8,  0,  -7,  6, -6, 12, -13,  6, -5, -2,   1,-10,  3, 10,
      4,  1,  8, -4,  -2, -2,  2,-13,   2,-12, 12, 12,  -2,-13,  0, -6,
      4,  1,  9,  3,  -6,-10, -3, -5,  -3,-13, -1,  1,   7,  5, 12,-11,
      4, -2,  5, -7, -13,  9, -9, -5,   7,  1,  8,  6,   7, -8,  7,  6,
     -7, -4, -7,  1,  -8, 11, -7, -8, -13,  6,-12, -8,   2,  4,  3,  9,
     10, -5, 12,  3,  -6, -5, -6,  7,   8, -3,  9, -8,   2,-12,  2,  8,
    -11, -2,-10,  3, -12,-13, -7, -9, -11,  0,-10, -5,   5, -3, 11,  8,
     -2,-13, -1, 12,  -1, -8,  0,  9, -13,-11,-12, -5, -10, -2,-10, 11,
     -3,  9, -2,-13,   2, -3,  3,  2,  -9,-13, -4,  0,  -4,  6, -3,-10,
     -4, 12, -2, -7,  -6,-11, -4,  9,   6, -3,  6, 11, -13, 11, -5,  5,
     11, 11, 12,  6,   7, -5, 12, -2,  -1, 12,  0,  7,  -4, -8, -3, -2,
     -7,  1, -6,  7, -13,-12, -8,-13,  -7, -2, -6, -8,  -8,  5, -6, -9,
     -5, -1, -4,  5, -13,  7, -8, 10,   1,  5,  5,-13,   1,  0, 10,-13,
      9, 12, 10, -1,   5, -8, 10, -9,  -1, 11,  1,-13,  -9, -3, -6,  2,
     -1,-10,  1, 12, -13,  1, -8,-10,   8,-11, 10, -6,   2,-13,  3, -6,
      7,-13, 12, -9, -10,-10, -5, -7, -10, -8, -8,-13,   4, -6,  8,  5,
      3, 12,  8,-13,  -4,  2, -3, -3,   5,-13, 10,-12,   4,-13,  5, -1,
     -9,  9, -4,  3,   0,  3,  3, -9, -12,  1, -6,  1,   3,  2,  4, -8,
    -10,-10,-10,  9,   8,-13, 12, 12,  -8,-12, -6, -5,   2,  2,  3,  7,
     10,  6, 11, -8,   6,  8,  8,-12,  -7, 10, -6,  5,  -3, -9, -3,  9,
     -1,-13, -1,  5,  -3, -7, -3,  4,  -8, -2, -8,  3,   4,  2, 12, 12,
      2, -5,  3, 11,   6, -9, 11,-13,   3, -1,  7, 12,  11, -1, 12,  4,
     -3,  0, -3,  6,   4,-11,  4, 12,   2, -4,  2,  1, -10, -6, -8,  1,
    -13,  7,-11,  1, -13, 12,-11,-13,   6,  0, 11,-13,   0, -1,  1,  4,
    -13,  3, -9, -2,  -9,  8, -6, -3, -13, -6, -8, -2,   5, -9,  8, 10,
      2,  7,  3, -9,  -1, -6, -1, -1,   9,  5, 11, -2,  11, -3, 12, -8,
      3,  0,  3,  5,  -1,  4,  0, 10,   3, -6,  4,  5, -13,  0,-10,  5,
      5,  8, 12, 11,   8,  9,  9, -6,   7, -4,  8,-12, -10,  4,-10,  9,
      7,  3, 12,  4,   9, -7, 10, -2,   7,  0, 12, -2,  -1, -6,  0,-11,
], dtype=np.int8).reshape(256, 4)

#: The pattern as ``(2, 512)`` float32: row 0 the x, row 1 the y of points ``2i`` and ``2i+1``.
_POINTS: NDArray[np.float32] = np.ascontiguousarray(
    ORB_PAIRS.astype(np.float32).reshape(512, 2).T)
#: A keypoint this far inside the level reads no point past its border (15 * sqrt(2), rounded).
_SAFE_PX = 22
#: OpenCV's ORB blur: 7x7, sigma 2 (float64 taps, as ``cv2.getGaussianKernel`` gives them).
_GAUSS = cv2.getGaussianKernel(7, 2.0)


def descriptor_blur(level: GrayImage) -> GrayImage:
    """The level as ORB's descriptor sees it: 7x7 Gaussian, sigma 2, reflected border."""
    return np.asarray(cv2.sepFilter2D(level, -1, _GAUSS, _GAUSS,
                                      borderType=cv2.BORDER_REFLECT_101), np.uint8)


@jit.kernel
def _rbrief(blurred: Any, xs: Any, ys: Any, angles: Any, points: Any, out: Any) -> None:
    """See :func:`rbrief`."""
    h, w = blurred.shape
    flat = blurred.ravel()
    n_pts = points.shape[1]
    px = points[0]
    py = points[1]
    offs = np.empty(n_pts, np.uint64)  # unsigned: no negative-index wraparound per read
    cols = np.empty(n_pts, np.float32)
    rows = np.empty(n_pts, np.float32)
    to_rad = np.float32(math.pi / 180.0)
    for k in range(xs.shape[0]):
        ang = np.float32(angles[k]) * to_rad
        a = np.float32(math.cos(ang))
        b = np.float32(math.sin(ang))
        cx = int(np.rint(xs[k]))
        cy = int(np.rint(ys[k]))
        for p in range(n_pts):
            cols[p] = np.rint(px[p] * a - py[p] * b)
            rows[p] = np.rint(px[p] * b + py[p] * a)
        if _SAFE_PX <= cx < w - _SAFE_PX and _SAFE_PX <= cy < h - _SAFE_PX:
            base = cy * w + cx
            for p in range(n_pts):
                offs[p] = np.uint64(base + np.int64(rows[p]) * w + np.int64(cols[p]))
        else:
            for p in range(n_pts):  # past the border: its mirror image (reflect 101)
                r = cy + np.int64(rows[p])
                c = cx + np.int64(cols[p])
                r = -r if r < 0 else (2 * h - 2 - r if r >= h else r)
                c = -c if c < 0 else (2 * w - 2 - c if c >= w else c)
                offs[p] = np.uint64(r * w + c)
        for byte in range(32):
            v = 0
            for j in range(8):
                i = 16 * byte + 2 * j
                v |= (flat[offs[i]] < flat[offs[i + 1]]) << j
            out[k, byte] = v


def warm_up() -> None:
    """Import numba and load (or compile) the kernels now: an extractor before its first image;
    a process that starts front-end workers, first, so that they load them from numba's cache
    instead of all compiling them at once."""
    if jit.AVAILABLE:
        img = np.zeros((48, 48), np.uint8)
        rbrief(img, np.full((1, 2), 24, np.float32), np.zeros(1, np.float32))


def rbrief(blurred: GrayImage, xy: NDArray[np.float32],
           angle: NDArray[np.float32]) -> NDArray[np.uint8]:
    """``(n, 32)`` uint8 descriptors of keypoints ``xy`` ``(n, 2)`` (pixels of the level) with
    ``angle`` ``(n,)`` (degrees) on ``blurred`` (:func:`descriptor_blur` of the level)."""
    if not jit.AVAILABLE:
        raise RuntimeError("edge.features.rbrief needs numba")
    out = np.empty((xy.shape[0], 32), np.uint8)
    if xy.shape[0]:
        _rbrief(np.ascontiguousarray(blurred), np.ascontiguousarray(xy[:, 0], np.float32),
                np.ascontiguousarray(xy[:, 1], np.float32),
                np.ascontiguousarray(angle, np.float32), _POINTS, out)
    return out
