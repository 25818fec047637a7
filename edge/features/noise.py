"""The image noise level, for FAST's low threshold: a corner fainter than the noise is noise.

ORB-SLAM2 takes FAST corners at a threshold of 20 grey levels and, in cells where none is found,
at 7. On a camera-like image (sensor noise of sigma 4 at 1280x720) the second pass finds mostly
noise: 13,900 corners on level 0 of a noisy robot frame against 1,900 on the same frame without
noise, which cost FAST's time and the extractor's, and are never found again in the next frame or
the other camera (the noise differs). :func:`noise_sigma` estimates the noise's standard
deviation from the image, so that the low threshold can be raised above it
(:class:`edge.features.orb.OrbConfig.noise_floor`) where, and only where, the image is noisy.

The estimator is Immerkaer's ("Fast noise variance estimation", 1996): the image filtered by the
3x3 kernel ``[[1, -2, 1], [-2, 4, -2], [1, -2, 1]]``, which cancels any locally linear intensity
and has gain ``sqrt(36) = 6`` on white noise; the median of its absolute response (robust to the
edges and corners a scene adds, as long as they cover less than half of the image) divided by
``6 * 0.6745`` (the median of ``|N(0, 1)|``). Only bands of rows are read (:data:`BAND_ROWS`
every :data:`BAND_STEP`): a quarter of the image is plenty for one number.
"""

from __future__ import annotations

import cv2
import numpy as np

from edge.types import GrayImage

#: Immerkaer's noise kernel (zero response to any plane; gain 6 on white noise).
KERNEL = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], dtype=np.float32)
#: Median of |z| for z ~ N(0, 1).
_MEDIAN_ABS = 0.6745
#: Rows per band read, and the row step between bands' starts.
BAND_ROWS = 8
BAND_STEP = 32


def noise_sigma(image: GrayImage) -> float:
    """Standard deviation (grey levels) of the white noise in ``image`` (uint8 ``(h, w)``).

    0.0 for an image too small to filter or whose flat half is noiseless.
    """
    h, w = image.shape
    if h < 3 or w < 3:
        return 0.0
    step = BAND_STEP if h >= 2 * BAND_STEP else h
    responses = []
    for y0 in range(0, h - 2, step):
        band = image[y0 : min(h, y0 + BAND_ROWS + 2)]  # 3 rows at least: y0 <= h - 3
        r = cv2.filter2D(band, cv2.CV_16S, KERNEL, borderType=cv2.BORDER_REPLICATE)
        responses.append(r[1:-1, 1:-1].ravel())
    flat = np.abs(np.concatenate(responses).astype(np.int32))
    return float(np.median(flat)) / (6.0 * _MEDIAN_ABS)
