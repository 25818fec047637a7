"""Intensity-centroid angles on patches whose centroid direction is known."""

from __future__ import annotations

import numpy as np

from edge.features.orientation import intensity_centroid_angle


def test_angle_points_towards_the_bright_side() -> None:
    yy, xx = np.mgrid[0:64, 0:64]
    x = np.array([32], dtype=np.intp)
    y = np.array([32], dtype=np.intp)
    cases = {0.0: xx > 32, 90.0: yy > 32, 180.0: xx < 32, 270.0: yy < 32, 45.0: (xx + yy) > 64}
    for expected, bright in cases.items():
        img = np.where(bright, 200, 20).astype(np.uint8)
        got = float(intensity_centroid_angle(img, x, y)[0])
        assert abs((got - expected + 180.0) % 360.0 - 180.0) < 1.0, (expected, got)


def test_flat_patch_and_no_keypoints() -> None:
    img = np.full((40, 40), 100, np.uint8)
    assert intensity_centroid_angle(img, np.zeros(0, np.intp), np.zeros(0, np.intp)).shape == (0,)
    # A flat patch has its centroid at the centre: atan2(0, 0) = 0.
    assert intensity_centroid_angle(img, np.array([20]), np.array([20]))[0] == 0.0


def test_the_compiled_moments_equal_the_numpy_ones() -> None:
    # The kernel and its numpy twin must give the same angles to the last bit (the descriptors
    # depend on them): random images, keypoints anywhere a disc fits, both radii in use.
    from edge.features import orientation

    rng = np.random.default_rng(5)
    for radius in (orientation.HALF_PATCH, 4):
        img = rng.integers(0, 256, (90, 130), dtype=np.uint8)
        x = rng.integers(radius, 130 - radius, 400).astype(np.intp)
        y = rng.integers(radius, 90 - radius, 400).astype(np.intp)
        got = intensity_centroid_angle(img, x, y, radius)
        m = orientation._moments_numpy(img, x, y, radius)
        want = np.mod(np.degrees(np.arctan2(m[:, 1], m[:, 0])), 360.0).astype(np.float32)
        np.testing.assert_array_equal(got, want)
