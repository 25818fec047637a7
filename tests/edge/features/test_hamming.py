"""Hamming distances against a bit-by-bit reference."""

from __future__ import annotations

import numpy as np
import pytest

from edge.features.hamming import hamming_indexed, hamming_matrix, hamming_pairs


def _reference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (np.unpackbits(a[:, None, :], axis=2) != np.unpackbits(b[None, :, :], axis=2)).sum(2)


def test_all_three_agree_with_counting_bits() -> None:
    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (50, 32), dtype=np.uint8)
    b = rng.integers(0, 256, (40, 32), dtype=np.uint8)
    ref = _reference(a, b)
    assert np.array_equal(hamming_matrix(a, b), ref)
    ia, ib = rng.integers(0, 50, 500), rng.integers(0, 40, 500)
    assert np.array_equal(hamming_indexed(a, ia, b, ib), ref[ia, ib])
    assert np.array_equal(hamming_pairs(a[:40], b), ref[np.arange(40), np.arange(40)])


def test_extremes() -> None:
    a = np.zeros((2, 32), np.uint8)
    b = np.stack([np.zeros(32, np.uint8), np.full(32, 255, np.uint8)])
    assert hamming_pairs(a, b).tolist() == [0, 256]
    single = a.copy()
    single[1, 17] = 0b00010000
    assert hamming_pairs(a, single).tolist() == [0, 1]


def test_wrong_width_is_refused() -> None:
    with pytest.raises(ValueError, match="32"):
        hamming_pairs(np.zeros((2, 16), np.uint8), np.zeros((2, 16), np.uint8))
