"""Keypoint orientation by intensity centroid (ORB's ``IC_Angle``), vectorised over keypoints.

The angle of a keypoint is the direction from its pixel to the centroid of the intensities in a
disc of radius 15 around it: ``atan2(m01, m10)`` with ``m10 = sum u * I``, ``m01 = sum v * I``,
``v`` pointing down, in degrees ``[0, 360)``: the convention OpenCV's ORB descriptors expect in
``KeyPoint.angle``.

The moments are integers (below ``2**24``: ``255 * 15 * 709`` at most), so the compiled kernel
(numba, one pass over each disc's rows) and the numpy twin (one matrix product over gathered
patches, float32) give the same values to the last bit, and the same angles; the kernel reads
each disc once instead of copying every patch (at 1280x720, ~3,000 keypoints: about 1.3 ms
instead of 5.8 per image, ``python -m bench.frontend_speed``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from edge import jit
from edge.types import GrayImage

#: Radius of the intensity-centroid disc (ORB's half patch size).
HALF_PATCH = 15


def _disc(radius: int) -> NDArray[np.bool_]:
    """``(2r+1, 2r+1)`` bool: the centroid disc, rows ``v`` and columns ``u`` from ``-r`` to
    ``r`` (the usual "integer circle" ``u**2 + v**2 <= r**2 + r``)."""
    v, u = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    inside: NDArray[np.bool_] = (u * u + v * v) <= radius * radius + radius
    return inside


def _disc_weights(radius: int) -> NDArray[np.float32]:
    """``((2r+1)**2, 2)`` float32: the flattened ``u`` and ``v`` weights of the centroid disc."""
    v, u = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    inside = _disc(radius)
    wu = np.where(inside, u, 0).astype(np.float32).ravel()
    wv = np.where(inside, v, 0).astype(np.float32).ravel()
    return np.stack([wu, wv], axis=1)


_WEIGHTS = _disc_weights(HALF_PATCH)


def _disc_half_widths(radius: int) -> NDArray[np.int64]:
    """``(2r+1,)`` int64: per row ``v`` of the disc, the largest ``|u|`` inside it."""
    return ((_disc(radius).sum(axis=1) - 1) // 2).astype(np.int64)


_HALF_WIDTHS = _disc_half_widths(HALF_PATCH)


@jit.kernel
def _moments_kernel(image: Any, x: Any, y: Any, half_widths: Any, out: Any) -> None:
    """``out[i] = (m10, m01)`` of the disc (rows ``-r..r``, row ``v`` spanning ``|u| <=
    half_widths[v + r]``) around ``(x[i], y[i])``, as exact integers in float32. Rows ``v``
    and ``-v`` are read together and a row's pixels ``u`` and ``-u`` too (the disc is
    symmetric): ``m10`` sums ``u * (I(u) - I(-u))``, ``m01`` sums ``v * (I(v) - I(-v))``."""
    w = image.shape[1]
    flat = image.ravel()
    r = (half_widths.shape[0] - 1) // 2
    for i in range(x.shape[0]):
        c = np.uint64(y[i] * w + x[i])  # unsigned: no negative-index wraparound per read
        m10: Any = 0
        m01: Any = 0
        for uc in range(1, r + 1):  # the centre row
            du = np.uint64(uc)
            m10 += uc * (np.int32(flat[c + du]) - np.int32(flat[c - du]))
        for v in range(1, r + 1):
            hw = half_widths[r + v]
            lo = c - np.uint64(v * w)  # row -v (up)
            hi = c + np.uint64(v * w)  # row +v (down)
            dv: Any = np.int32(flat[hi]) - np.int32(flat[lo])
            for uu in range(1, hw + 1):
                u = np.uint64(uu)
                a_p = np.int32(flat[hi + u])
                a_m = np.int32(flat[hi - u])
                b_p = np.int32(flat[lo + u])
                b_m = np.int32(flat[lo - u])
                m10 += uu * ((a_p - a_m) + (b_p - b_m))
                dv += (a_p + a_m) - (b_p + b_m)
            m01 += v * dv
        out[i, 0] = np.float32(m10)
        out[i, 1] = np.float32(m01)


def intensity_centroid_angle(
    image: GrayImage, x: NDArray[np.intp], y: NDArray[np.intp], radius: int = HALF_PATCH
) -> NDArray[np.float32]:
    """Orientation (degrees, ``[0, 360)``) of the intensity centroid around integer pixels.

    ``image`` is uint8 ``(h, w)``; ``x``, ``y`` are ``(n,)`` integer pixel positions at least
    ``radius`` from the border. The angle is ``atan2(m01, m10)`` with ``v`` pointing down, the
    convention of OpenCV's ORB descriptors.
    """
    if x.size == 0:
        return np.zeros(0, np.float32)
    if jit.AVAILABLE:
        half = _HALF_WIDTHS if radius == HALF_PATCH else _disc_half_widths(radius)
        m = np.empty((x.size, 2), np.float32)
        _moments_kernel(np.ascontiguousarray(image), np.ascontiguousarray(x, np.int64),
                        np.ascontiguousarray(y, np.int64), half, m)
    else:
        m = _moments_numpy(image, x, y, radius)
    return np.mod(np.degrees(np.arctan2(m[:, 1], m[:, 0])), 360.0).astype(np.float32)


def _moments_numpy(
    image: GrayImage, x: NDArray[np.intp], y: NDArray[np.intp], radius: int
) -> NDArray[np.float32]:
    """``(n, 2)`` float32 ``m10, m01``: the twin of :func:`_moments_kernel`."""
    weights = _WEIGHTS if radius == HALF_PATCH else _disc_weights(radius)
    k = 2 * radius + 1
    h, w = image.shape
    # (h-k+1, w-k+1, k, k) windows as a strided view; fancy indexing copies only the n patches.
    windows = as_strided(image, (h - k + 1, w - k + 1, k, k), image.strides * 2, writeable=False)
    patches = windows[y - radius, x - radius].reshape(x.size, k * k).astype(np.float32)
    m: NDArray[np.float32] = patches @ weights  # (n, 2): m10, m01 in one pass over the patches
    return m


def warm_up() -> None:
    """Load (or compile) the moments kernel now (see :func:`edge.features.orb.warm_up`)."""
    if jit.AVAILABLE:
        intensity_centroid_angle(np.zeros((40, 40), np.uint8), np.array([20]), np.array([20]))
