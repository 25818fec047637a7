"""Descriptor distances, the keypoint grid and one-to-one selection."""

from __future__ import annotations

import numpy as np
import pytest

from edge.slam.matching import KeypointGrid, best_unique, hamming, hamming_matrix, match_brute_force


def test_hamming_counts_differing_bits() -> None:
    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (50, 32), dtype=np.uint8)
    b = rng.integers(0, 256, (50, 32), dtype=np.uint8)
    ref = np.unpackbits(a ^ b, axis=1).sum(axis=1)
    np.testing.assert_array_equal(hamming(a, b), ref)
    np.testing.assert_array_equal(hamming_matrix(a, b)[np.arange(50), np.arange(50)], ref)
    np.testing.assert_array_equal(hamming(a, a), np.zeros(50))


def test_grid_finds_exactly_the_keypoints_in_each_box() -> None:
    rng = np.random.default_rng(1)
    xy = rng.uniform([0, 0], [640, 480], (800, 2))
    grid = KeypointGrid(xy, 640, 480, cell_px=16.0)
    q = rng.uniform([-20, -20], [660, 500], (200, 2))
    r = rng.uniform(1, 40, 200)
    qi, ki = grid.pairs_within(q, r)
    got = set(zip(qi.tolist(), ki.tolist(), strict=True))
    d = np.abs(xy[None, :, :] - q[:, None, :])
    want = np.argwhere((d[..., 0] <= r[:, None]) & (d[..., 1] <= r[:, None]))
    assert got == {(int(a), int(b)) for a, b in want}


@pytest.mark.parametrize("cell", [16.0, 32.0])
def test_grid_boxes_on_clusters_cell_borders_and_the_image_edge(cell: float) -> None:
    """Dense clusters, keypoints exactly on cell borders and at the image edge, boxes of up to
    several cells and past the image: every pair in the box, once, grouped by query."""
    rng = np.random.default_rng(2)
    xy = np.concatenate([
        rng.normal([300, 200], 3, (300, 2)),  # a cluster: many keypoints per cell
        np.c_[np.arange(0, 640, 16.0), np.full(40, 64.0)],  # on cell borders
        np.c_[np.full(20, 639.5), np.linspace(0, 479.5, 20)],  # the last column
        rng.uniform([0, 0], [640, 480], (400, 2)),
    ])
    grid = KeypointGrid(xy, 640, 480, cell_px=cell)
    q = np.concatenate([rng.normal([300, 200], 10, (100, 2)), np.array([[64.0, 64.0],
                        [0.0, 0.0], [639.9, 479.9], [-30.0, 240.0]]),
                        rng.uniform([-50, -50], [690, 530], (200, 2))])
    r = np.concatenate([rng.uniform(0.5, 60, q.shape[0] - 1), [0.0]])
    qi, ki = grid.pairs_within(q, r)
    assert np.all(np.diff(qi) >= 0)
    got = list(zip(qi.tolist(), ki.tolist(), strict=True))
    assert len(got) == len(set(got))
    d = np.abs(xy[None, :, :] - q[:, None, :])
    want = np.argwhere((d[..., 0] <= r[:, None]) & (d[..., 1] <= r[:, None]))
    assert set(got) == {(int(a), int(b)) for a, b in want}


def test_best_unique_keeps_one_match_per_query_and_per_keypoint() -> None:
    qi = np.array([0, 0, 1, 1, 2])
    ki = np.array([5, 6, 5, 7, 7])
    d = np.array([10, 40, 5, 60, 30])
    m = best_unique(qi, ki, d, th=50, ratio=1.0)
    # query 0 best 5 (10) loses keypoint 5 to query 1 (5); query 2 takes 7
    assert sorted(zip(m.query.tolist(), m.train.tolist(), strict=True)) == [(1, 5), (2, 7)]
    # ratio test: query 0's best (10) is not clearly better than its second (40)? 10 < 0.3*40
    m = best_unique(np.array([0, 0]), np.array([1, 2]), np.array([20, 30]), th=50, ratio=0.6)
    assert len(m) == 0
    m = best_unique(np.array([0, 0]), np.array([1, 2]), np.array([10, 30]), th=50, ratio=0.6)
    assert m.train.tolist() == [1]


def test_brute_force_finds_noisy_copies() -> None:
    rng = np.random.default_rng(2)
    train = rng.integers(0, 256, (300, 32), dtype=np.uint8)
    perm = rng.permutation(300)[:100]
    query = train[perm].copy()
    query[:, 0] ^= 0x0F  # 4 bits off
    m = match_brute_force(query, train, th=50, ratio=0.8)
    assert len(m) == 100
    np.testing.assert_array_equal(m.train, perm[m.query])
