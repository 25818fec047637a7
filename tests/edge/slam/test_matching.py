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


def _projection_problem(seed: int, n: int = 1500, m: int = 1200) -> tuple:
    """Keypoints of a 1280x720 frame and map points that project near copies of them (noisy
    descriptors, some random; a third of the keypoints twins of others), some behind the
    camera, outside the image, out of their scale range or seen from behind; a camera turned a
    little."""
    from edge.slam.geometry import se3_exp
    from edge.slam.matching import ProjectionQuery

    rng = np.random.default_rng(seed)
    w, h, f = 1280, 720, 700.0
    kp_xy = np.c_[rng.uniform(0, w, n), rng.uniform(0, h, n)]
    kp_octave = rng.integers(0, 8, n).astype(np.int32)
    kp_desc = rng.integers(0, 256, (n, 32), dtype=np.uint8)
    kp_u_right = np.where(rng.random(n) < 0.7, kp_xy[:, 0] - rng.uniform(0, 60, n), np.nan)
    third = n // 3  # twins: the same descriptor a pixel away (ties, and the ratio test)
    kp_xy[-third:] = kp_xy[:third] + rng.uniform(-1, 1, (third, 2))
    kp_desc[-third:] = kp_desc[:third]
    kp_octave[-third:] = kp_octave[:third]
    T = se3_exp(rng.normal(0, 0.02, 6))
    src = rng.integers(0, n, m)
    z = rng.uniform(1, 10, m)
    z[:40] *= -1  # behind
    uv = kp_xy[src] + rng.normal(0, 3, (m, 2))
    uv[40:80] += 900  # outside
    cam_pts = np.c_[(uv[:, 0] - 640) * z / f, (uv[:, 1] - 360) * z / f, z]
    Tinv = np.linalg.inv(T)
    xyz = cam_pts @ Tinv[:3, :3].T + Tinv[:3, 3]
    desc = kp_desc[src].copy()
    flip = rng.random((m, 32)) < 0.06
    desc[flip] ^= rng.integers(1, 256, int(flip.sum()), dtype=np.uint8)
    bad = rng.random(m) < 0.2
    desc[bad] = rng.integers(0, 256, (int(bad.sum()), 32), dtype=np.uint8)
    ref_dist = np.abs(z) * rng.uniform(0.5, 1.5, m)
    ref_dist[80:120] *= 20  # out of the scale range
    centre = Tinv[:3, 3]
    normal = (xyz - centre) / np.linalg.norm(xyz - centre, axis=1, keepdims=True)
    normal[120:160] *= -1  # seen from behind
    query = ProjectionQuery(xyz, desc, ref_dist, kp_octave[src], normal)
    kwargs = dict(kp_xy=kp_xy, kp_octave=kp_octave, kp_desc=kp_desc, kp_u_right=kp_u_right,
                  available=rng.random(n) < 0.9, camera_fx_fy_cx_cy_bf=(f, f, 640.0, 360.0, 84.0),
                  image_size=(w, h), radius_px=7.5)
    return T, query, kwargs


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("ratio", [0.8, 1.0])
def test_the_compiled_projection_search_finds_the_same_matches_as_numpys(
        seed: int, ratio: float, monkeypatch: pytest.MonkeyPatch) -> None:
    from edge import jit
    from edge.slam.matching import ProjectionQuery, search_by_projection

    assert jit.AVAILABLE
    T, query, kw = _projection_problem(seed)
    if seed % 2:  # no normals: no viewing-angle test
        query = ProjectionQuery(query.xyz, query.descriptor, query.ref_dist, query.ref_octave)
    compiled, vis_c = search_by_projection(T, query, ratio=ratio, **kw)
    monkeypatch.setattr(jit, "AVAILABLE", False)
    vectorised, vis_v = search_by_projection(T, query, ratio=ratio, **kw)
    assert 100 < len(compiled) < vis_c.sum() < len(vis_c) - 100
    np.testing.assert_array_equal(vis_c, vis_v)
    np.testing.assert_array_equal(compiled.query, vectorised.query)
    np.testing.assert_array_equal(compiled.train, vectorised.train)
    np.testing.assert_array_equal(compiled.distance, vectorised.distance)
