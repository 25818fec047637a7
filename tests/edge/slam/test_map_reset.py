"""A new map after a long loss: point uids stay unique and local mapping keeps working."""

from __future__ import annotations

import numpy as np

from edge.slam.keyframe import KeyFrame
from edge.slam.local_mapping import LocalMapping, MappingConfig
from edge.slam.map import Map
from tests.edge.slam.synthetic import make_frame, make_scene


def _keyframe(m: Map, scene, index: int) -> KeyFrame:
    f, _ = make_frame(scene, index, np.eye(4), noise_px=0.0, seed=index)
    f.T_cam_world = np.eye(4)
    kf = KeyFrame.from_frame(m.new_keyframe_id(), f)
    m.add_keyframe(kf)
    return kf


def test_local_mapping_survives_a_new_map_after_a_big_one() -> None:
    """Rows of the old map beyond the new table's 4096 must not reach the new table."""
    scene = make_scene(n_points=3000, seed=31)
    m = Map()
    mapper = LocalMapping(m, MappingConfig(local_ba=False), None)
    kf = _keyframe(m, scene, 0)
    kps = np.flatnonzero(np.isfinite(kf.depth_m) & (kf.depth_m > 0))[:1500]
    for _ in range(3):  # 4500 rows; the keyframe's own points are the last 1500
        m.create_stereo_points(kf, kps)
    assert m.points.capacity > 4096 and int(kf.point_rows.max()) >= 4096
    mapper.process_keyframe(kf)  # its new points are now "recent"
    m.reset()
    kf2 = _keyframe(m, scene, 1)
    kps2 = np.flatnonzero(np.isfinite(kf2.depth_m) & (kf2.depth_m > 0))[:300]
    m.create_stereo_points(kf2, kps2)
    mapper.process_keyframe(kf2)  # used to raise IndexError: index 4096 is out of bounds
    assert m.points.n_alive == 300 and mapper.error is None


def test_point_uids_stay_unique_across_a_new_map() -> None:
    scene = make_scene(n_points=800, seed=32)
    m = Map()
    kf = _keyframe(m, scene, 0)
    kps = np.flatnonzero(np.isfinite(kf.depth_m) & (kf.depth_m > 0))[:200]
    before = m.points.uid[m.create_stereo_points(kf, kps)].copy()
    m.reset()
    assert m.map_id == 1
    kf2 = _keyframe(m, scene, 1)
    after = m.points.uid[m.create_stereo_points(kf2, kps)].copy()
    assert np.intersect1d(before, after).shape[0] == 0
    assert after.min() > before.max()


def test_local_ba_finishing_after_a_new_map_writes_nothing_back() -> None:
    """A bundle adjustment that was running when the map was reset leaves the new map alone."""
    from edge.slam.bundle_adjustment import solve_schur
    from edge.slam.local_ba import LocalBundleAdjuster

    scene = make_scene(n_points=3000, seed=33)
    m = Map()
    kf = _keyframe(m, scene, 0)
    kps = np.flatnonzero(np.isfinite(kf.depth_m) & (kf.depth_m > 0))[:1500]
    for _ in range(3):
        m.create_stereo_points(kf, kps)
    kf_b = _keyframe(m, scene, 1)
    for r, k in zip(kf.point_rows[kps].tolist(), kps.tolist(), strict=True):
        m.add_observation(r, kf_b, k)
    m.update_covisibility(kf)

    def solver_during_which_the_map_is_reset(problem, cam, should_stop=None):  # type: ignore[no-untyped-def]
        result = solve_schur(problem, cam, should_stop=should_stop)
        m.reset()
        return result

    LocalBundleAdjuster(solver=solver_during_which_the_map_is_reset)(m, kf)
    assert m.map_id == 1 and m.points.n_alive == 0
