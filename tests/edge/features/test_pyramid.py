"""Pyramid sizes and the exact level-to-level-0 coordinate mapping."""

from __future__ import annotations

import numpy as np

from edge.features.pyramid import build_pyramid


def test_level_sizes() -> None:
    pyr = build_pyramid(np.zeros((480, 752), np.uint8))
    assert [lv.shape for lv in pyr.levels] == [
        (round(480 / 1.2**i), round(752 / 1.2**i)) for i in range(8)
    ]


def test_level_pixels_map_to_where_their_content_came_from() -> None:
    # Gaussian blobs (sigma 6 px) at known sub-pixel level-0 positions: the intensity centroid
    # of each blob on a level, mapped to level 0, must land on the true position.
    centres = np.array([[100.3, 120.7], [376.0, 240.0], [611.8, 377.2]])
    yy, xx = np.mgrid[0:480, 0:752].astype(np.float64)
    img = np.zeros((480, 752))
    for cx, cy in centres:
        img += 200.0 * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * 6.0**2))
    pyr = build_pyramid(np.rint(img).astype(np.uint8))
    for level in (1, 3, 5, 7):
        lv = pyr.levels[level].astype(np.float64)
        ly, lx = np.mgrid[0 : lv.shape[0], 0 : lv.shape[1]].astype(np.float64)
        found = []
        for cx, cy in centres:
            near = (np.abs(lx - (cx + 0.5) / pyr.scale_x[level]) < 12) & (
                np.abs(ly - (cy + 0.5) / pyr.scale_y[level]) < 12
            )
            wgt = lv * near
            found.append([(wgt * lx).sum() / wgt.sum(), (wgt * ly).sum() / wgt.sum()])
        xy0 = pyr.to_level0(np.array(found, dtype=np.float32), level)
        assert np.abs(xy0 - centres).max() < 0.2
        if level == 7:  # the nominal mapping x0 = x_l * 1.2**l is 0.9 to 1.3 px off here
            assert np.abs(np.array(found) * 1.2**level - centres).min() > 0.8
        back = pyr.to_level(xy0, np.full(len(xy0), level, np.int32))
        assert np.allclose(back, found, atol=1e-3)


def test_levels_are_views_of_one_flat_buffer() -> None:
    rng = np.random.default_rng(0)
    pyr = build_pyramid(rng.integers(0, 256, (480, 752), dtype=np.uint8))
    for lvl, lv in enumerate(pyr.levels):
        h, w = lv.shape
        assert pyr.widths[lvl] == w
        assert np.shares_memory(lv, pyr.flat)
        # Pixel (x, y) of level l is flat[offsets[l] + y * w + x].
        y, x = h - 3, w - 5
        assert pyr.flat[pyr.offsets[lvl] + y * w + x] == lv[y, x]
    assert pyr.flat.size == sum(lv.size for lv in pyr.levels)
