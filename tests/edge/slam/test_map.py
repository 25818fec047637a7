"""Map bookkeeping: observations, erasure, reuse of rows with fresh uids, covisibility."""

from __future__ import annotations

import numpy as np

from edge.features.types import Keypoints
from edge.slam.keyframe import KeyFrame
from edge.slam.map import Map
from tests.edge.slam.synthetic import CAMERA


def _kf(m: Map, n: int = 40, stereo: bool = True) -> KeyFrame:
    rng = np.random.default_rng(len(m.keyframes))
    kps = Keypoints(rng.uniform(0, 400, (n, 2)).astype(np.float32), np.zeros(n, np.int32),
                    np.zeros(n, np.float32), np.ones(n, np.float32),
                    rng.integers(0, 256, (n, 32), dtype=np.uint8))
    ur = np.full(n, 100.0) if stereo else np.full(n, np.nan)
    kf = KeyFrame(m.new_keyframe_id(), 0, 0, kps, ur, np.full(n, 5.0), CAMERA, np.eye(4),
                  np.full(n, -1, np.int64))
    m.add_keyframe(kf)
    return kf


def test_erasing_a_point_clears_every_reference_and_its_row_gets_a_new_uid() -> None:
    m = Map()
    a, b = _kf(m), _kf(m, stereo=False)
    rows = m.create_stereo_points(a, np.arange(20))
    for i, r in enumerate(rows.tolist()):
        m.add_observation(r, b, i)
    assert m.points.n_obs[rows[0]] == 3  # stereo counts 2, mono 1
    uid = int(m.points.uid[rows[0]])
    m.erase_point(int(rows[0]))
    assert a.point_rows[0] == -1 and b.point_rows[0] == -1
    new = m.create_stereo_points(a, np.array([30]))
    assert new[0] == rows[0]  # the row is reused...
    assert m.points.uid[new[0]] > uid  # ...under a new uid


def test_covisibility_counts_shared_points_both_ways() -> None:
    m = Map()
    a, b, c = _kf(m), _kf(m), _kf(m)
    rows = m.create_stereo_points(a, np.arange(30))
    for i, r in enumerate(rows[:20].tolist()):
        m.add_observation(r, b, i)
    for i, r in enumerate(rows[:5].tolist()):
        m.add_observation(r, c, i)
    m.update_covisibility(a)
    assert a.covisible == {b.id: 20}  # c shares 5 < 15
    assert b.covisible == {a.id: 20}


def test_erasing_a_keyframe_drops_points_nobody_else_sees() -> None:
    m = Map()
    a, b = _kf(m), _kf(m)
    rows = m.create_stereo_points(a, np.arange(10))
    m.add_observation(int(rows[0]), b, 0)
    m.erase_keyframe(a.id)
    assert m.points.alive[rows[0]]
    assert not m.points.alive[rows[1:]].any()
    assert m.points.n_obs[rows[0]] == 2


def test_local_point_rows_are_the_live_rows_of_the_keyframes_minus_the_excluded() -> None:
    m = Map()
    a, b, c = _kf(m), _kf(m), _kf(m)
    ra = m.create_stereo_points(a, np.arange(30))
    rb = m.create_stereo_points(b, np.arange(10))
    for i, r in enumerate(ra[:15].tolist()):  # b also sees half of a's points
        m.add_observation(r, b, 20 + i)
    m.create_stereo_points(c, np.arange(5))  # not asked for
    m.erase_point(int(ra[3]))
    got = m.local_point_rows([a, b], exclude=np.array([ra[7], rb[2]]))
    want = sorted((set(ra.tolist()) | set(rb.tolist())) - {int(ra[3]), int(ra[7]), int(rb[2])})
    assert got.dtype == np.int64 and got.tolist() == want
    assert m.local_point_rows([]).size == 0
