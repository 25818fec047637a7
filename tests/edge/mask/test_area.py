"""The network's input shrunk by area averaging: OpenCV's INTER_AREA, to its 8-bit rounding."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from edge import jit
from edge.mask import area

SIZES = [(1280, 720), (752, 480), (640, 360), (333, 197), (320, 192), (1001, 203)]


def _image(w: int, h: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    smooth = cv2.GaussianBlur(rng.integers(0, 256, (h, w), dtype=np.uint8), (0, 0), 4)
    noisy = smooth.astype(np.int64) * 3 - 250 + rng.integers(0, 60, (h, w))
    return np.clip(noisy, 0, 255).astype(np.uint8)  # flat black/white areas, edges, noise


@pytest.mark.parametrize(("w", "h"), SIZES)
def test_the_shrunk_image_is_opencvs_area_resize_to_half_a_grey_level(w: int, h: int) -> None:
    img = _image(w, h, w + h)
    out = np.empty((192, 320), np.float32)
    area.shrink_normalised(img, out, 1.0, 0.0)
    ref = cv2.resize(img, (320, 192), interpolation=cv2.INTER_AREA).astype(np.float32)
    assert np.abs(out - ref).max() <= 0.5 + 1e-3
    if jit.AVAILABLE and (w, h) != (320, 192):
        # unrounded: the kernel really ran (OpenCV's values are whole numbers)
        assert np.abs(out - np.rint(out)).max() > 0.01


def test_the_normalisation_is_applied_and_a_flat_image_stays_flat() -> None:
    img = np.full((480, 752), 200, np.uint8)
    out = np.empty((192, 320), np.float32)
    std, mean = 0.25, 0.5
    area.shrink_normalised(img, out, 1.0 / (255.0 * std), mean / std)
    np.testing.assert_allclose(out, (200 / 255.0 - mean) / std, atol=1e-5)


def test_without_the_kernels_it_is_opencvs_resize_then_the_normalisation(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(jit, "AVAILABLE", False)
    img = _image(752, 480, 3)
    out = np.empty((192, 320), np.float32)
    area.shrink_normalised(img, out, 0.5, 3.0)
    ref = cv2.resize(img, (320, 192), interpolation=cv2.INTER_AREA).astype(np.float32)
    np.testing.assert_array_equal(out, ref * np.float32(0.5) - np.float32(3.0))


def test_an_image_smaller_than_the_input_is_resized_by_opencv() -> None:
    img = _image(200, 100, 4)
    out = np.empty((192, 320), np.float32)
    area.shrink_normalised(img, out, 1.0, 0.0)
    ref = cv2.resize(img, (320, 192), interpolation=cv2.INTER_AREA).astype(np.float32)
    np.testing.assert_array_equal(out, ref)


@pytest.mark.parametrize(("n_in", "n_out"), [(1280, 320), (720, 192), (752, 320), (481, 192),
                                             (5, 5), (7, 1)])
def test_the_weights_cover_each_footprint_once(n_in: int, n_out: int) -> None:
    first, w = area.area_weights(n_in, n_out)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-6)
    assert (first >= 0).all() and (first + w.shape[1] <= n_in).all()
    # every source pixel's weights over the outputs add up to its share n_out / n_in
    per_px = np.zeros(n_in)
    for j in range(n_out):
        per_px[first[j]: first[j] + w.shape[1]] += w[j]
    np.testing.assert_allclose(per_px, n_out / n_in, atol=1e-6)


def test_a_whole_factor_averages_blocks() -> None:
    first, w = area.area_weights(1280, 320)
    assert first[:3].tolist() == [0, 4, 8]
    np.testing.assert_allclose(w[0, :4], 0.25)
    assert w[0, 4:].sum() == 0.0
    with pytest.raises(ValueError, match="n_out <= n_in"):
        area.area_weights(100, 200)
