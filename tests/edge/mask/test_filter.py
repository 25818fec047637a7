"""Keypoints on dynamic pixels are dropped; the others are kept untouched."""

from __future__ import annotations

import numpy as np

from edge.features.types import Keypoints
from edge.mask.filter import drop_dynamic, dynamic_at


def _keypoints(xy: list[tuple[float, float]]) -> Keypoints:
    n = len(xy)
    return Keypoints(
        xy=np.array(xy, dtype=np.float32).reshape(n, 2),
        octave=np.arange(n, dtype=np.int32) % 8,
        angle=np.zeros(n, np.float32),
        response=np.arange(n, dtype=np.float32),
        descriptors=np.tile(np.arange(n, dtype=np.uint8)[:, None], (1, 32)),
    )


def test_known_mask_removes_exactly_the_keypoints_on_it() -> None:
    mask = np.zeros((100, 200), dtype=bool)
    mask[20:40, 50:80] = True  # 30 x 20 block
    grid = [(float(x), float(y)) for y in range(0, 100, 5) for x in range(0, 200, 5)]
    kp = _keypoints(grid)
    inside = sum(1 for x, y in grid if 50 <= x < 80 and 20 <= y < 40)  # 6 x 4 = 24
    kept = drop_dynamic(kp, mask)
    assert inside == 24
    assert len(kept) == len(kp) - inside
    assert not mask[kept.xy[:, 1].astype(int), kept.xy[:, 0].astype(int)].any()
    # The survivors keep every field, in order.
    keep = ~dynamic_at(kp.xy, mask)
    assert np.array_equal(kept.descriptors, kp.descriptors[keep])
    assert np.array_equal(kept.octave, kp.octave[keep])


def test_sub_pixel_positions_use_the_nearest_pixel() -> None:
    mask = np.zeros((10, 10), dtype=bool)
    mask[5, 5] = True
    xy = np.array([[5.4, 4.6], [5.6, 5.0], [4.6, 5.4], [5.0, 5.6]], dtype=np.float32)
    assert dynamic_at(xy, mask).tolist() == [True, False, True, False]


def test_no_mask_keeps_everything() -> None:
    kp = _keypoints([(1.0, 2.0), (3.0, 4.0)])
    assert drop_dynamic(kp, None) is kp
    assert len(drop_dynamic(Keypoints.empty(), np.ones((4, 4), bool))) == 0
