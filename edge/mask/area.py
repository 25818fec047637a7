"""The network's input: the image shrunk by area averaging and normalised, in one compiled pass.

The mask networks are trained on images shrunk with OpenCV's ``INTER_AREA`` (each output pixel
the mean of the source pixels its footprint covers, partly covered ones weighted by the covered
share). For the ratios a camera gives (1280x720 or 752x480 to 320x192: 4 x 3.75, 2.35 x 2.5)
OpenCV takes its general, unvectorised path: 1.8-2.4 ms per 1280x720 frame and 0.8-1.2 ms per
752x480 frame on the 2-core AMD EPYC, ten times its bilinear resize (BENCHMARKS.md, 2026-12-21,
ninth sitting). This kernel computes the same weighted means separably (the rows' weighted sum,
vectorised over contiguous rows, then the columns') and writes the normalised float input
directly: 0.3-0.6 ms at 1280x720, 0.4 ms at 752x480. It does not round to 8 bits before the
normalisation as OpenCV does, so its values differ from ``normalise(cv2.resize(...,
INTER_AREA))`` by at most half a grey level (``tests/edge/mask/test_area.py``).

Where numba is missing, or the image is not larger than the input in both directions,
:func:`shrink_normalised` is OpenCV's resize followed by the normalisation, as before.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from edge import jit
from edge.types import GrayImage

F32 = NDArray[np.float32]


@lru_cache(maxsize=16)
def area_weights(n_in: int, n_out: int) -> tuple[NDArray[np.int64], F32]:
    """For each of ``n_out`` output pixels along an axis of ``n_in`` source pixels (``n_in >=
    n_out``): the first source pixel it covers ``(n_out,)`` and the weights of it and the next
    ``K - 1`` ``(n_out, K)`` (the covered share of each over the footprint's length; zero past
    the footprint), with every ``first + K <= n_in``."""
    if n_out < 1 or n_in < n_out:
        raise ValueError(f"area weights need 1 <= n_out <= n_in, got {n_in} -> {n_out}")
    s = n_in / n_out
    k = min(n_in, math.ceil(s) + 1)
    first = np.empty(n_out, np.int64)
    weights = np.zeros((n_out, k), np.float64)
    for j in range(n_out):
        a, b = j * s, (j + 1) * s
        lo = min(math.floor(a), n_in - k)
        first[j] = lo
        for c in range(k):
            px = lo + c
            weights[j, c] = max(0.0, min(px + 1.0, b) - max(float(px), a)) / s
    return first, weights.astype(np.float32)


@jit.kernel
def _shrink(img: Any, x0: Any, xw: Any, y0: Any, yw: Any, scale: Any, offset: Any,
            out: Any) -> None:
    """``out[i, j] = scale * sum_rc yw[i, r] xw[j, c] img[y0[i] + r, x0[j] + c] - offset``:
    per output row, the weighted sum of its source rows (contiguous, so vectorised), then the
    columns' weighted sums of that."""
    oh, ow = out.shape
    w = img.shape[1]
    kx = xw.shape[1]
    ky = yw.shape[1]
    acc = np.empty(w, np.float32)
    for i in range(oh):
        acc[:] = 0.0
        for r in range(ky):
            g = yw[i, r]
            if g == 0.0:
                continue
            row = img[y0[i] + r]
            for x in range(w):
                acc[x] += g * np.float32(row[x])
        for j in range(ow):
            s = np.float32(0.0)
            b = x0[j]
            for c in range(kx):
                s += xw[j, c] * acc[b + c]
            out[i, j] = s * scale - offset


def shrink_normalised(img: GrayImage, out: F32, scale: float, offset: float) -> None:
    """Write ``img`` shrunk to ``out``'s ``(h, w)`` by area averaging, times ``scale`` minus
    ``offset`` (the normalisation ``(v / 255 - mean) / std`` is ``scale = 1 / (255 std)``,
    ``offset = mean / std``), into ``out`` (float32, C-contiguous)."""
    oh, ow = out.shape
    h, w = img.shape
    if jit.AVAILABLE and h >= oh and w >= ow and img.dtype == np.uint8:
        x0, xw = area_weights(w, ow)
        y0, yw = area_weights(h, oh)
        _shrink(np.ascontiguousarray(img), x0, xw, y0, yw, np.float32(scale),
                np.float32(offset), out)
        return
    small = cv2.resize(img, (ow, oh), interpolation=cv2.INTER_AREA)
    np.multiply(small, np.float32(scale), out=out, casting="unsafe")
    out -= np.float32(offset)


def warm_up() -> None:
    """Load (or compile) the kernel now, not on the first frame."""
    if jit.AVAILABLE:
        shrink_normalised(np.zeros((8, 8), np.uint8), np.empty((4, 4), np.float32), 1.0, 0.0)
