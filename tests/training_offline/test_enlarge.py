"""The object enlarged: the sample's own object pasted into a crop, magnified, labelled dynamic."""

from __future__ import annotations

import dataclasses

import numpy as np

from training_offline.dataset import AugmentParams, Sample, augment
from training_offline.enlarge import EnlargeParams, largest_part, paste_object


def _frame() -> tuple[np.ndarray, np.ndarray]:
    """A 480x752 frame: a far 20x16 object (grey 200, a dark stripe across it) on grey 40, and
    a second, smaller labelled part (grey 120) that is not the object."""
    img = np.full((480, 752), 40, np.uint8)
    mask = np.zeros((480, 752), bool)
    img[100:116, 300:320] = 200
    img[106:110, 300:320] = 90  # the stripe: rows 6-9 of the object's 16
    mask[100:116, 300:320] = True
    img[400:404, 50:54] = 120
    mask[400:404, 50:54] = True
    return img, mask


def test_largest_part_is_the_object() -> None:
    _, mask = _frame()
    assert largest_part(mask) == (300, 100, 20, 16)
    assert largest_part(np.zeros((8, 8), bool)) is None


def test_the_pasted_object_is_magnified_dynamic_and_alone_changes_the_crop() -> None:
    img, mask = _frame()
    crop = np.full((96, 160), 60, np.uint8)
    lab = np.zeros((96, 160), np.uint8)
    rng = np.random.default_rng(0)
    heights = []
    for _ in range(40):
        out, m = paste_object(crop, lab, (img, mask), rng, EnlargeParams(p=1.0))
        changed = out != crop
        assert (m[changed] == 1).all()  # every pasted pixel is labelled dynamic
        assert (m.astype(bool) == changed).mean() > 0.99  # and nothing else is
        assert set(np.unique(out[changed])) <= set(range(85, 201))  # the object's greys only
        if m.any():
            rows = np.nonzero(m.any(axis=1))[0]
            if rows[0] > 0 and rows[-1] < 95:  # wholly inside the crop
                heights.append(rows[-1] - rows[0] + 1)
                # the stripe comes along, magnified: dark rows in the object's middle
                r = rows[0] + (rows[-1] - rows[0]) // 2
                mid = out[r, m[r] > 0]
                assert mid.min() < 150
    assert heights, "no paste lay wholly inside the crop"
    # sizes drawn over 0.4..2 of the crop's height: all larger than the far object's 16 px
    assert min(heights) >= 0.4 * 96 - 2 and max(heights) <= 96
    assert max(heights) > 1.5 * min(heights)  # of many sizes


def test_a_label_too_small_is_not_pasted() -> None:
    img = np.full((480, 752), 40, np.uint8)
    mask = np.zeros((480, 752), bool)
    mask[10:14, 10:14] = True  # 16 px < min_pixels
    crop = np.full((96, 160), 60, np.uint8)
    out, m = paste_object(crop, np.zeros((96, 160), np.uint8), (img, mask),
                          np.random.default_rng(0), EnlargeParams(p=1.0))
    assert (out == crop).all() and not m.any()


def test_augment_shows_the_far_object_close_up() -> None:
    img, mask = _frame()
    s = Sample(img, mask)
    plain = AugmentParams(max_noise=0.0, brightness=0.0, contrast=(1.0, 1.0), blur_p=0.0,
                          zoom_fraction=0.0, zoom_out_fraction=0.0)
    rng = np.random.default_rng(1)
    without = [augment(s, 160, 96, rng, plain)[1].mean() for _ in range(60)]
    pasting = dataclasses.replace(plain, enlarge=EnlargeParams(p=1.0))
    with_ = [augment(s, 160, 96, rng, pasting)[1].mean() for _ in range(60)]
    # unzoomed crops hardly ever hold the far object; with the paste every crop holds it large
    assert np.mean(without) < 0.01
    assert np.mean(with_) > 0.1
    assert np.mean([v > 0 for v in with_]) > 0.9
