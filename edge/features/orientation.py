"""Keypoint orientation by intensity centroid (ORB's ``IC_Angle``), vectorised over keypoints.

The angle of a keypoint is the direction from its pixel to the centroid of the intensities in a
disc of radius 15 around it: ``atan2(m01, m10)`` with ``m10 = sum u * I``, ``m01 = sum v * I``,
``v`` pointing down, in degrees ``[0, 360)``: the convention OpenCV's ORB descriptors expect in
``KeyPoint.angle``.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from edge.types import GrayImage

#: Radius of the intensity-centroid disc (ORB's half patch size).
HALF_PATCH = 15


def _disc_weights(radius: int) -> NDArray[np.float32]:
    """``((2r+1)**2, 2)`` float32: the flattened ``u`` and ``v`` weights of the centroid disc."""
    v, u = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    inside = (u * u + v * v) <= radius * radius + radius  # the usual "integer circle"
    wu = np.where(inside, u, 0).astype(np.float32).ravel()
    wv = np.where(inside, v, 0).astype(np.float32).ravel()
    return np.stack([wu, wv], axis=1)


_WEIGHTS = _disc_weights(HALF_PATCH)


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
    weights = _WEIGHTS if radius == HALF_PATCH else _disc_weights(radius)
    k = 2 * radius + 1
    h, w = image.shape
    # (h-k+1, w-k+1, k, k) windows as a strided view; fancy indexing copies only the n patches.
    windows = as_strided(image, (h - k + 1, w - k + 1, k, k), image.strides * 2, writeable=False)
    patches = windows[y - radius, x - radius].reshape(x.size, k * k).astype(np.float32)
    m = patches @ weights  # (n, 2): m10, m01 in one pass over the patches
    return np.mod(np.degrees(np.arctan2(m[:, 1], m[:, 0])), 360.0).astype(np.float32)
