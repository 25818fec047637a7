"""The noise estimate on images whose noise is known."""

from __future__ import annotations

import numpy as np
import pytest

from edge.features.noise import noise_sigma
from tests.edge.features.synthetic import textured


def _noisy(img: np.ndarray, sigma: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(np.rint(img + rng.normal(0.0, sigma, img.shape)), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("sigma", [2.0, 4.0, 8.0])
def test_white_noise_on_a_flat_or_a_shaded_image_is_measured(sigma: float) -> None:
    # Flat, and a smooth intensity ramp (which the kernel cancels): the estimate is the noise.
    yy, xx = np.mgrid[0:480, 0:752]
    for base in (np.full((480, 752), 120.0), 60.0 + 0.1 * xx + 0.05 * yy):
        got = noise_sigma(_noisy(base, sigma))
        assert abs(got - sigma) < 0.1 * sigma, (sigma, got)


def test_a_scene_without_noise_reads_nearly_none_and_its_noise_is_still_found() -> None:
    # Shapes and edges everywhere: the median ignores them.
    scene = textured(720, 1280, seed=3, blur=1.0).astype(np.float64)
    assert noise_sigma(scene.astype(np.uint8)) < 1.0
    got = noise_sigma(_noisy(scene, 4.0))
    assert 3.4 < got < 4.8, got


def test_tiny_images() -> None:
    assert noise_sigma(np.zeros((2, 50), np.uint8)) == 0.0
    assert noise_sigma(np.zeros((10, 10), np.uint8)) == 0.0
