"""edge.features.fast: FAST scores computed from the image are OpenCV's KeyPoint responses."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from edge.features.fast import corner_scores
from edge.sources.replay import open_replay

REPO = Path(__file__).resolve().parents[3]


def _images() -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    noise = rng.integers(0, 256, (97, 131), dtype=np.uint8)
    smooth = cv2.GaussianBlur(rng.integers(0, 256, (120, 160), dtype=np.uint8), (5, 5), 1.0)
    with open_replay(REPO / "recordings" / "hard_dragon") as src:
        scene = np.ascontiguousarray(src[10].left)
    noisy = np.clip(scene.astype(np.float64) + rng.normal(0, 4, scene.shape), 0, 255)
    saturated = np.where(rng.random((80, 90)) < 0.5, 0, 255).astype(np.uint8)
    return [noise, smooth, scene, noisy.astype(np.uint8), saturated]


@pytest.mark.parametrize("threshold", [1, 7, 20, 60])
def test_scores_are_opencvs_responses(threshold: int) -> None:
    # Random noise, a smooth texture, a rendered scene, the scene with sensor noise and a
    # black-and-white image (differences of 255: the extremes of the score): every corner's
    # score, at any detection threshold, is the response OpenCV gave it.
    checked = 0
    for img in _images():
        kps = cv2.FastFeatureDetector.create(threshold, True).detect(img)
        checked += len(kps)
        xy = np.asarray(cv2.KeyPoint.convert(kps), np.float32).reshape(-1, 2)
        want = np.array([k.response for k in kps], np.float32)
        np.testing.assert_array_equal(corner_scores(img, xy), want)
    assert checked > 100


def test_a_corner_found_at_a_threshold_scores_at_least_that() -> None:
    img = _images()[3]
    strong = cv2.FastFeatureDetector.create(20, True).detect(img)
    xy = np.asarray(cv2.KeyPoint.convert(strong), np.float32).reshape(-1, 2)
    assert (corner_scores(img, xy) >= 20).all()


def test_no_corners_no_scores() -> None:
    assert corner_scores(np.zeros((10, 10), np.uint8), np.zeros((0, 2), np.float32)).shape == (0,)
