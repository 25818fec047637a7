"""Triangulation between keyframes and monocular two-view initialisation, on known geometry."""

from __future__ import annotations

import numpy as np

from edge.slam.geometry import se3_exp
from edge.slam.keyframe import KeyFrame
from edge.slam.map import Map
from edge.slam.monocular import MonocularInitializer, reconstruct_two_view
from edge.slam.triangulation import triangulate_keyframes
from edge.transforms import invert_T
from tests.edge.slam.synthetic import make_frame, make_scene


def _kf(scene, index, T, kf_id):
    f, pid = make_frame(scene, index, T, noise_px=0.0, stereo=False)
    f.T_cam_world = T
    return KeyFrame.from_frame(kf_id, f), pid


def test_triangulated_points_are_the_scene_points() -> None:
    scene = make_scene(n_points=800, seed=11)
    T1 = np.eye(4)
    T2 = se3_exp(np.array([-0.3, 0.0, -0.05, 0.0, 0.02, 0.0]))
    kf1, pid1 = _kf(scene, 0, T1, 0)
    kf2, pid2 = _kf(scene, 0, T2, 1)
    new = triangulate_keyframes(kf1, kf2)
    assert new.xyz.shape[0] > 400
    assert (pid1[new.kp1] == pid2[new.kp2]).all()  # every correspondence is right
    np.testing.assert_allclose(new.xyz, scene.xyz[pid1[new.kp1]], atol=1e-4)  # float32 pixels


def test_no_points_without_parallax() -> None:
    scene = make_scene(n_points=300, seed=12)
    kf1, _ = _kf(scene, 0, np.eye(4), 0)
    kf2, _ = _kf(scene, 0, np.eye(4), 1)
    assert triangulate_keyframes(kf1, kf2).xyz.shape[0] == 0


def test_essential_two_view_recovers_motion_up_to_scale() -> None:
    scene = make_scene(n_points=600, seed=13)
    T2 = se3_exp(np.array([-0.25, 0.03, -0.1, 0.01, 0.03, 0.0]))
    f1, pid1 = make_frame(scene, 0, np.eye(4), noise_px=0.0, stereo=False, clutter=0)
    f2, pid2 = make_frame(scene, 0, T2, noise_px=0.0, stereo=False, clutter=0)
    common = np.intersect1d(pid1, pid2)
    i1 = np.searchsorted(pid1, common)
    i2 = np.searchsorted(pid2, common)
    res = reconstruct_two_view(f1.uv[i1], f2.uv[i2], f1.camera.K)
    assert res is not None and res.model == "essential"
    np.testing.assert_allclose(res.T21[:3, :3], T2[:3, :3], atol=1e-5)
    t_true = T2[:3, 3] / np.linalg.norm(T2[:3, 3])
    np.testing.assert_allclose(res.T21[:3, 3], t_true, atol=1e-4)
    scale = np.linalg.norm(T2[:3, 3])
    np.testing.assert_allclose(res.xyz * scale, scene.xyz[common[res.match_index]], atol=1e-3)


def test_planar_scene_picks_the_homography() -> None:
    rng = np.random.default_rng(14)
    scene = make_scene(n_points=600, seed=14)
    scene.xyz[:, 2] = 4.0 + 0.0 * rng.random(600)  # all points on the plane z = 4
    T2 = se3_exp(np.array([-0.3, 0.0, 0.0, 0.0, 0.02, 0.0]))
    f1, pid1 = make_frame(scene, 0, np.eye(4), noise_px=0.0, stereo=False, clutter=0)
    f2, pid2 = make_frame(scene, 0, T2, noise_px=0.0, stereo=False, clutter=0)
    common = np.intersect1d(pid1, pid2)
    res = reconstruct_two_view(f1.uv[np.searchsorted(pid1, common)],
                               f2.uv[np.searchsorted(pid2, common)], f1.camera.K)
    assert res is not None and res.model == "homography"
    np.testing.assert_allclose(res.T21[:3, :3], T2[:3, :3], atol=1e-4)


def test_monocular_initializer_builds_a_unit_median_depth_map() -> None:
    scene = make_scene(n_points=1500, seed=15)
    init = MonocularInitializer()
    m = Map()
    T1 = np.eye(4)
    T2 = se3_exp(np.array([-0.3, 0.0, -0.05, 0.0, 0.02, 0.0]))
    f1, _ = make_frame(scene, 0, T1, noise_px=0.1, stereo=False)
    f2, _ = make_frame(scene, 1, T2, noise_px=0.1, stereo=False)
    assert init.try_initialize(f1, m) is None
    kf = init.try_initialize(f2, m)
    assert kf is not None and len(m.keyframes) == 2
    rows = kf.point_rows[kf.point_rows >= 0]
    assert rows.shape[0] > 300
    depth = (m.points.xyz[rows] @ np.eye(3).T)[:, 2]  # first keyframe is the world
    assert abs(np.median(depth) - 1.0) < 0.05
    # the motion direction is the true one; the scale is arbitrary
    c_est = invert_T(kf.T_cam_world)[:3, 3]
    c_true = invert_T(T2)[:3, 3]
    cos = c_est @ c_true / np.linalg.norm(c_est) / np.linalg.norm(c_true)
    assert cos > 0.999


def test_no_motion_gives_no_reconstruction() -> None:
    scene = make_scene(n_points=400, seed=16)
    f1, _ = make_frame(scene, 0, np.eye(4), noise_px=0.0, stereo=False, clutter=0)
    assert reconstruct_two_view(f1.uv, f1.uv.copy(), f1.camera.K) is None


def _assert_no_map_from_a_still_camera(moving_fraction: float,
                                       velocity: tuple[float, float, float]) -> Map:
    """Two views from a still camera while ``moving_fraction`` of the points move by
    ``velocity`` (m per frame): no map, and the first view kept as the reference."""
    scene = make_scene(n_points=1500, seed=18, moving_fraction=moving_fraction, moves_from=1,
                       object_velocity=velocity)
    f1, _ = make_frame(scene, 0, np.eye(4), noise_px=0.5, stereo=False)
    f2, _ = make_frame(scene, 1, np.eye(4), noise_px=0.5, stereo=False)
    init = MonocularInitializer()
    m = Map()
    assert init.try_initialize(f1, m) is None
    assert init.try_initialize(f2, m) is None and len(m.keyframes) == 0
    assert init.reference is f1  # kept while the camera is still
    return m


def test_a_still_camera_with_a_moving_object_makes_no_map() -> None:
    # a third of the points move rigidly (an object the mask missed) while the camera is still:
    # the two-view fit finds a motion with enough parallax, but most of the image did not move
    # (without the gate this scene makes a map: the test fails with the rule removed)
    m = _assert_no_map_from_a_still_camera(moving_fraction=0.3, velocity=(0.1, 0.0, 0.0))
    # the camera then moves: the map is made from the same reference
    T3 = se3_exp(np.array([-0.3, 0.0, -0.05, 0.0, 0.02, 0.0]))
    still = make_scene(n_points=1500, seed=17)  # the object back at rest, for a clean check
    f1s, _ = make_frame(still, 0, np.eye(4), noise_px=0.1, stereo=False)
    f3s, _ = make_frame(still, 1, T3, noise_px=0.1, stereo=False)
    init = MonocularInitializer()
    assert init.try_initialize(f1s, m) is None
    assert init.try_initialize(f3s, m) is not None


def test_a_still_camera_makes_no_map_even_when_the_moving_object_is_the_majority() -> None:
    # 70 % of the matches on an object the mask missed, moving while the camera stands still:
    # their median displacement passes the parallax gate, but 30 % of the image did not move
    # at all (without the unmoved-share rule this scene makes a map: the test fails then)
    _assert_no_map_from_a_still_camera(moving_fraction=0.7, velocity=(0.1, 0.05, 0.0))


def test_the_motion_gate_is_half_the_minimum_parallax_in_pixels() -> None:
    from edge.slam.monocular import MIN_PARALLAX_DEG, camera_moved

    px = 0.5 * 458.0 * np.tan(np.radians(MIN_PARALLAX_DEG))  # 2.0 px at fx 458
    p1 = np.zeros((10, 2))
    moved = np.zeros((10, 2))
    moved[:, 0] = px * 1.05  # all moved just enough
    assert camera_moved(p1, moved, 458.0)
    moved[:, 0] = px * 0.95
    assert not camera_moved(p1, moved, 458.0)
    moved[:4, 0] = 50.0  # 4 of 10 moved a lot, the rest not at all
    moved[4:, 0] = 0.0
    assert not camera_moved(p1, moved, 458.0)
    assert not camera_moved(np.zeros((0, 2)), np.zeros((0, 2)), 458.0)


def test_the_gate_allows_a_few_unmoved_matches_and_no_more() -> None:
    from edge.slam.monocular import MAX_UNMOVED_SHARE, UNMOVED_PX, camera_moved

    n = 100
    p1 = np.zeros((n, 2))
    moved = np.zeros((n, 2))
    moved[:, 0] = 10.0
    k = int(MAX_UNMOVED_SHARE * n)  # points at infinity or at the focus of expansion
    moved[:k, 0] = 0.9 * UNMOVED_PX  # jitter within a pixel and a half: did not move
    assert camera_moved(p1, moved, 458.0)
    moved[: k + 1, 0] = 0.9 * UNMOVED_PX  # one more: the still background of a still camera
    assert not camera_moved(p1, moved, 458.0)
    moved[: k + 1, 0] = 1.1 * UNMOVED_PX  # they moved a little: a camera that moves slowly
    assert camera_moved(p1, moved, 458.0)
