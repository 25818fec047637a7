"""Stereo tracking end to end on synthetic observations with known poses."""

from __future__ import annotations

import numpy as np

from edge.slam.local_mapping import LocalMapping, MappingConfig
from edge.slam.map import Map
from edge.slam.stereo_init import StereoInitializer
from edge.slam.tracking import Tracker
from edge.slam.tracking_types import TrackingConfig, TrackingState
from edge.transforms import invert_T
from tests.edge.slam.synthetic import Scene, make_frame, make_scene, trajectory


def _tracker(local_ba: bool = False) -> tuple[Tracker, LocalMapping]:
    m = Map()
    mapper = LocalMapping(m, MappingConfig(local_ba=local_ba), None)
    return Tracker(m, StereoInitializer(300), mapper, TrackingConfig()), mapper


def _run(scene: Scene, n: int, noise: float = 0.05):
    tr, mapper = _tracker()
    out = []
    for i, T in enumerate(trajectory(n)):
        f, pid = make_frame(scene, i, T, noise_px=noise)
        out.append((tr.track(f), f, pid, T))
    return tr, mapper, out


def test_tracks_a_static_scene_with_millimetre_error() -> None:
    tr, mapper, out = _run(make_scene(seed=1), 40)
    assert all(r.state is TrackingState.OK for r, *_ in out)
    for r, _f, _pid, T in out:
        assert r.T_world_cam is not None
        err = np.linalg.norm(r.T_world_cam[:3, 3] - invert_T(T)[:3, 3])
        assert err < 3e-3
    assert len(tr.map.keyframes) >= 1
    assert mapper.stats.keyframes == len(tr.map.keyframes)


def test_first_pose_is_the_world_origin_and_initialisation_is_logged() -> None:
    tr, _, out = _run(make_scene(seed=2), 2)
    r0 = out[0][0]
    assert r0.T_world_cam is not None
    np.testing.assert_array_equal(r0.T_world_cam, np.eye(4))
    assert tr.state_changes and "initialised" in tr.state_changes[0][1]


def test_a_moving_object_comes_out_as_outliers() -> None:
    """At the frame the object starts to move, every match on it is an outlier, every match on
    the static scene an inlier, and the pose stays right. (The object jumps about 6 px in that
    frame: its points are matched again only within the local-map search's window at the
    refined pose, a bit under half of them here; the wide motion-model matches are dropped.)"""
    scene = make_scene(seed=3, moving_fraction=0.05, moves_from=15, object_velocity=(0.05, 0, 0))
    _, _, out = _run(scene, 16, noise=0.02)
    r, f, pid, T = out[15]
    matched = f.point_rows >= 0
    on_object = np.zeros(len(f), bool)
    on_object[pid >= 0] = scene.moving[pid[pid >= 0]]
    assert (matched & on_object).sum() > 0.3 * scene.moving.sum()
    assert f.outlier[matched & on_object].all()
    assert not f.outlier[matched & ~on_object].any()
    assert r.T_world_cam is not None
    assert np.linalg.norm(r.T_world_cam[:3, 3] - invert_T(T)[:3, 3]) < 2e-3
    # before it moved, the object's matches were inliers
    _, f14, pid14, _ = out[14]
    m14 = (f14.point_rows >= 0) & (pid14 >= 0)
    m14[m14] = scene.moving[pid14[m14]]
    assert m14.sum() > 0 and not f14.outlier[m14].any()


def test_clutter_keypoints_never_match() -> None:
    _, _, out = _run(make_scene(seed=4), 10)
    for _r, f, pid, _T in out[1:]:
        assert (f.point_rows[pid < 0] < 0).all()


def test_no_pose_is_emitted_when_the_view_is_lost() -> None:
    scene = make_scene(seed=5)
    tr, _ = _tracker()
    traj = trajectory(6)
    for i, T in enumerate(traj):
        tr.track(make_frame(scene, i, T)[0])
    # a frame of a completely different scene: nothing to track
    other = make_scene(seed=99)
    f, _ = make_frame(other, 6, traj[-1])
    r = tr.track(f)
    assert r.state is TrackingState.LOST
    assert r.T_world_cam is None
    assert any("lost" in msg for _, msg in tr.state_changes)
    # back to the real scene: relocalised, with the right pose
    f, _ = make_frame(scene, 7, traj[-1])
    r = tr.track(f)
    assert r.state is TrackingState.OK
    assert r.T_world_cam is not None
    np.testing.assert_allclose(r.T_world_cam[:3, 3], invert_T(traj[-1])[:3, 3], atol=3e-3)


def test_a_new_map_is_started_after_a_long_loss() -> None:
    scene = make_scene(seed=6)
    m = Map()
    tr = Tracker(m, StereoInitializer(300), LocalMapping(m, MappingConfig(), None),
                 TrackingConfig(new_map_after_lost=3))
    traj = trajectory(4)
    for i, T in enumerate(traj):
        tr.track(make_frame(scene, i, T)[0])
    other = make_scene(seed=98)
    states = [tr.track(make_frame(other, 4 + k, traj[-1])[0]).state for k in range(5)]
    assert TrackingState.LOST in states
    assert m.map_id == 1
    assert any("starting map 1" in msg for _, msg in tr.state_changes)
    assert states[-1] is TrackingState.OK  # the other scene became the new map


def test_monocular_tracks_every_frame_including_those_before_initialisation() -> None:
    from bench.metrics import ate_rmse
    from edge.slam.monocular import MonocularInitializer
    from edge.trajectory import Trajectory

    scene = make_scene(n_points=2500, seed=7)
    m = Map()
    tr = Tracker(m, MonocularInitializer(), LocalMapping(m, MappingConfig(mono=True), None),
                 TrackingConfig(mono=True))
    traj = trajectory(30, step=0.03)
    poses: dict[int, np.ndarray] = {}
    init_at = None
    for i, T in enumerate(traj):
        f, _ = make_frame(scene, i, T, noise_px=0.1, stereo=False)
        r = tr.track(f)
        for q in r.recovered:
            assert q.T_world_cam is not None
            poses[q.index] = q.T_world_cam
        if r.T_world_cam is not None:
            if init_at is None:
                init_at = i
            poses[i] = r.T_world_cam
    assert init_at is not None and init_at > 1  # it did need a baseline first
    assert sorted(poses) == list(range(30))  # ...and still every frame has a pose
    t_ns = np.arange(30, dtype=np.int64) * 50_000_000
    gt = Trajectory.from_matrices(t_ns, np.array([invert_T(T) for T in traj]))
    est = Trajectory.from_matrices(t_ns, np.array([poses[i] for i in range(30)]))
    assert ate_rmse(gt, est, align="sim3").rmse_m < 0.01
