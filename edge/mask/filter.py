"""Drop keypoints that lie on dynamic pixels.

A keypoint at sub-pixel ``(x, y)`` (full-resolution coordinates) is dynamic when the mask pixel
nearest to it, ``mask[round(y), round(x)]``, is True. Positions outside the mask are clamped to its
border (keypoints always lie inside the image they were detected on).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from edge.features.types import Keypoints
from edge.types import BoolMask


def dynamic_at(xy: NDArray[np.floating], mask: BoolMask) -> NDArray[np.bool_]:
    """``(n,)`` bool: True where the ``(n, 2)`` positions fall on a True pixel of ``mask``."""
    if xy.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    h, w = mask.shape
    cols = np.clip(np.rint(xy[:, 0]), 0, w - 1).astype(np.intp)
    rows = np.clip(np.rint(xy[:, 1]), 0, h - 1).astype(np.intp)
    return np.asarray(mask[rows, cols], dtype=bool)


def drop_dynamic(keypoints: Keypoints, mask: BoolMask | None) -> Keypoints:
    """The keypoints not on dynamic pixels (all of them when ``mask`` is None)."""
    if mask is None or len(keypoints) == 0:
        return keypoints
    return keypoints.subset(~dynamic_at(keypoints.xy, mask))
