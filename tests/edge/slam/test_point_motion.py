"""New close points of a stereo keyframe must not have moved (``edge.slam.point_motion``)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from edge.slam.frame import Frame
from edge.slam.keyframe import KeyFrame
from edge.slam.keyframe_insertion import create_close_points
from edge.slam.local_mapping import LocalMapping, MappingConfig
from edge.slam.map import Map
from edge.slam.point_motion import (
    LONG_CHECK_SPAN_S,
    check_gap_frames,
    seen_elsewhere,
    still_since,
)
from edge.slam.stereo_init import StereoInitializer
from edge.slam.tracking import Tracker
from edge.slam.tracking_types import TrackingConfig
from tests.edge.slam.synthetic import Scene, make_frame, make_scene, trajectory


def test_a_static_point_passes_and_a_moved_one_does_not() -> None:
    """A keyframe 3 frames after an earlier one; half the points (the "object") moved 2 cm per
    frame in between, about 7 px at their 3-4.5 m: the check keeps the static ones and holds back
    the moved ones, and a corner the earlier frame never saw (clutter) is not vouched for."""
    scene = make_scene(n_points=1500, seed=11, moving_fraction=0.3, moves_from=0,
                       object_velocity=(0.02, 0.0, 0.0))
    poses = trajectory(8)
    earlier, _ = make_frame(scene, 2, poses[2], noise_px=0.1)
    earlier.T_cam_world = poses[2]
    now, pid = make_frame(scene, 5, poses[5], noise_px=0.1)
    now.T_cam_world = poses[5]
    kf = KeyFrame.from_frame(0, now)
    kps = np.flatnonzero(np.isfinite(kf.depth_m) & (kf.depth_m > 0))
    still = still_since(kf, kps, earlier)
    scene_idx = pid[kps]
    static = (scene_idx >= 0) & ~scene.moving[np.maximum(scene_idx, 0)]
    moved = (scene_idx >= 0) & scene.moving[np.maximum(scene_idx, 0)]
    assert static.sum() > 300 and moved.sum() > 150
    assert still[static].mean() > 0.9
    assert still[moved].mean() < 0.05
    # an earlier frame without a pose vouches for nothing
    assert not still_since(kf, kps, make_frame(scene, 2, poses[2], clutter=0)[0]).any()


def _slow_mover_frames() -> tuple[Scene, dict[int, Frame], NDArray[np.int64]]:
    """A still camera (tracked, at the origin) at frames 0, 17 and 20; 30 % of the points drift
    0.2 cm per frame (about 0.2 px a frame at 3-4.5 m). Returns the scene, the frames and the
    scene point index per keypoint of frame 20 (the keyframe's)."""
    scene = make_scene(n_points=1500, seed=12, moving_fraction=0.3, moves_from=0,
                       object_velocity=(0.002, 0.0, 0.0))
    frames = {}
    for i in (0, 17, 20):
        frames[i], pid = make_frame(scene, i, np.eye(4), noise_px=0.1)
        frames[i].T_cam_world = np.eye(4)
    return scene, frames, pid


def test_a_slow_mover_passes_the_short_check_and_is_caught_by_the_long_one() -> None:
    """A still camera; the object drifts 0.2 cm per frame (about 0.2 px a frame at 3-4.5 m): in
    3 frames it stays inside the short check's tolerance, in 20 it is seen well away from where
    a static point would be. Static points are not seen elsewhere, and a point the older frame
    did not see (hidden there) is not judged by it."""
    scene, frames, pid = _slow_mover_frames()
    kf = KeyFrame.from_frame(0, frames[20])
    kps = np.flatnonzero(np.isfinite(kf.depth_m) & (kf.depth_m > 0))
    scene_idx = pid[kps]
    static = (scene_idx >= 0) & ~scene.moving[np.maximum(scene_idx, 0)]
    moved = (scene_idx >= 0) & scene.moving[np.maximum(scene_idx, 0)]
    assert static.sum() > 300 and moved.sum() > 150
    short = still_since(kf, kps, frames[17])
    assert short[static].mean() > 0.9 and short[moved].mean() > 0.9  # too slow for it
    elsewhere = seen_elsewhere(kf, kps, frames[0])
    assert elsewhere[moved].mean() > 0.9
    assert elsewhere[static].mean() < 0.02
    hidden, _ = _masked(*make_frame(scene, 0, np.eye(4), noise_px=0.1), scene.moving)
    hidden.T_cam_world = np.eye(4)
    assert not seen_elsewhere(kf, kps, hidden)[moved].any()


def test_a_keyframe_maps_no_slow_mover_when_it_has_the_older_frame() -> None:
    """``create_close_points`` with the short check only maps the slowly drifting object's close
    points; with the older frame as well it holds them back and still maps the static ones."""
    scene, frames, pid = _slow_mover_frames()
    on_object = {}
    for name, long_ago in (("short only", None), ("both", frames[0])):
        m = Map()
        kf = KeyFrame.from_frame(m.new_keyframe_id(), frames[20])
        m.add_keyframe(kf)
        create_close_points(kf, m, close_depth_m=100.0, earlier=frames[17], long_ago=long_ago)
        made = np.flatnonzero(kf.point_rows >= 0)
        idx = pid[made]
        on_object[name] = int(scene.moving[idx[idx >= 0]].sum())
        static_made = int((~scene.moving[idx[idx >= 0]]).sum())
        assert static_made > 300, name
    assert on_object["short only"] > 150
    assert on_object["both"] < 5


def test_the_older_frame_is_about_0_6_s_back() -> None:
    assert LONG_CHECK_SPAN_S is not None
    assert check_gap_frames(20.0, LONG_CHECK_SPAN_S) == 12
    assert check_gap_frames(30.0, LONG_CHECK_SPAN_S) == 18


@pytest.mark.parametrize("fps, gap", [(20.0, 3), (30.0, 4), (10.0, 2), (1.0, 1)])
def test_the_earlier_frame_is_about_0_15_s_back(fps: float, gap: int) -> None:
    assert check_gap_frames(fps) == gap


def _masked(f: Frame, pid: NDArray[np.int64], drop: NDArray[np.bool_]
            ) -> tuple[Frame, NDArray[np.int64]]:
    """``f`` without the keypoints of scene points ``drop`` (what a mask removes)."""
    keep = np.flatnonzero((pid < 0) | ~drop[np.maximum(pid, 0)])
    return Frame(f.index, f.t_ns, f.keypoints.subset(keep), f.u_right[keep], f.depth_m[keep],
                 f.camera), pid[keep]


def _track_behind_a_leaky_mask(check: bool) -> tuple[float, int, int]:
    """Track a scene whose close object moves from the second frame on, behind a mask that
    covers 85 % of it (a fixed part leaks, as where a network misses part of an object): the
    largest position error, the new close points held back and the map's points at the end."""
    scene = make_scene(n_points=2500, seed=12, moving_fraction=0.25, moves_from=1,
                       object_velocity=(0.004, 0.0, 0.002))
    rng = np.random.default_rng(0)
    masked = scene.moving & (rng.random(scene.moving.shape[0]) < 0.85)
    m = Map()
    mapper = LocalMapping(m, MappingConfig(local_ba=False), None)
    tr = Tracker(m, StereoInitializer(300), mapper, TrackingConfig(check_new_point_motion=check))
    err = 0.0
    for i, T in enumerate(trajectory(60, step=0.06)):
        f, _ = _masked(*make_frame(scene, i, T, noise_px=0.05), masked)
        r = tr.track(f)
        assert r.T_world_cam is not None
        err = max(err, float(np.linalg.norm(r.T_world_cam[:3, 3] - np.linalg.inv(T)[:3, 3])))
    return err, tr.new_points_held_back, int(m.points.n_alive)


def test_keyframes_do_not_map_the_part_of_a_moving_object_the_mask_missed() -> None:
    """Without the check the leaking part enters the map through the keyframes' close points
    and drags the camera 12 cm along with the object; with it the error stays about a centimetre
    (the leak is still matched by local mapping's triangulation now and then)."""
    err_with, held, n_with = _track_behind_a_leaky_mask(True)
    err_without, held_without, n_without = _track_behind_a_leaky_mask(False)
    assert held_without == 0 and held > 100
    assert err_without > 0.08
    assert err_with < 0.03
    assert n_with > 0.6 * n_without  # the static scene is still mapped
