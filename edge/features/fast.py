"""FAST corner scores, compiled: what ``KeyPoint.response`` holds, without reading the objects.

``cv2.FastFeatureDetector.detect`` returns one Python ``KeyPoint`` per corner. The extractor
takes their positions with ``cv2.KeyPoint.convert`` (C++), but their scores only one attribute
read at a time: on camera-like images (sensor noise, 1280x720) 15,000-20,000 corners per image,
about 4 ms of Python (BENCHMARKS.md, 2026-12-21, eighth sitting). The score is a function of the
image around the corner, OpenCV's ``cornerScore<16>``: the largest threshold for which 9
contiguous pixels of the radius-3 circle are all brighter than the centre by more, or all
darker, minus one; it does not depend on the threshold the corner was found with. This kernel
computes it for given positions without branches (OpenCV's early exits only skip arcs that
cannot raise the score; on noisy images they are mispredicted branches: 2.2x slower), about 40 ns
a corner. ``tests/edge/features/test_fast.py`` checks it against OpenCV's responses.

(A compiled FAST *detector* giving OpenCV's corners exactly was written in the seventh sitting
and ran 2.5-10x slower than OpenCV's vectorised one, objects included; it was not kept.)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from edge import jit
from edge.types import GrayImage

#: The circle, ``(dx, dy)`` in OpenCV's order (``makeOffsets`` for pattern size 16).
CIRCLE = np.array([[0, 3], [1, 3], [2, 2], [3, 1], [3, 0], [3, -1], [2, -2], [1, -3],
                   [0, -3], [-1, -3], [-2, -2], [-3, -1], [-3, 0], [-3, 1], [-2, 2], [-1, 3]],
                  np.int64)


@jit.kernel
def _scores(img: Any, xs: Any, ys: Any, off: Any, out: Any) -> None:
    """See :func:`corner_scores`. ``off`` ``(16,)`` uint64: the circle's flat offsets, negative
    ones as their two's complement (an unsigned sum wraps to the pixel: no negative-index
    check per read)."""
    w = img.shape[1]
    flat = img.ravel()
    d = np.empty(25, np.int32)
    for i in range(xs.shape[0]):
        c = np.uint64(ys[i] * w + xs[i])
        v = np.int32(flat[c])
        for k in range(16):
            d[k] = v - np.int32(flat[c + off[k]])
        for k in range(9):
            d[16 + k] = d[k]
        a0 = np.int32(0)  # the darker arcs: centre minus circle > a0 on 9 in a row
        b0 = np.int32(0)  # the brighter ones, negated
        for k in range(0, 16, 2):
            a = min(d[k + 1], d[k + 2], d[k + 3], d[k + 4], d[k + 5], d[k + 6], d[k + 7],
                    d[k + 8])
            a0 = max(a0, min(a, d[k]), min(a, d[k + 9]))
            b = max(d[k + 1], d[k + 2], d[k + 3], d[k + 4], d[k + 5], d[k + 6], d[k + 7],
                    d[k + 8])
            b0 = min(b0, max(b, d[k]), max(b, d[k + 9]))
        out[i] = max(a0, -b0) - 1


def warm_up() -> None:
    """Load (or compile) the kernel now (see :func:`edge.features.rbrief.warm_up`)."""
    if jit.AVAILABLE:
        corner_scores(np.zeros((8, 8), np.uint8), np.full((1, 2), 4, np.float32))


def corner_scores(img: GrayImage, xy: NDArray[np.float32]) -> NDArray[np.float32]:
    """``(n,)`` float32 FAST scores (OpenCV's ``KeyPoint.response``) of the corners at ``xy``
    ``(n, 2)`` (integer positions of ``img``, at least 3 pixels inside it: where
    ``cv2.FastFeatureDetector`` found them)."""
    if not jit.AVAILABLE:
        raise RuntimeError("edge.features.fast needs numba")
    out = np.empty(xy.shape[0], np.int32)
    if xy.shape[0]:
        img = np.ascontiguousarray(img, np.uint8)
        w = img.shape[1]
        off = (CIRCLE[:, 1] * w + CIRCLE[:, 0]).astype(np.int64).view(np.uint64)
        _scores(img, np.rint(xy[:, 0]).astype(np.int64), np.rint(xy[:, 1]).astype(np.int64),
                off, out)
    return out.astype(np.float32)
