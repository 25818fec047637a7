"""The labels of the final optimisation: wrong matches of the first search do not stay."""

from __future__ import annotations

import numpy as np
import pytest

from edge.features.types import Keypoints
from edge.slam.frame import Frame
from edge.slam.geometry import se3_exp, transform_points
from edge.slam.local_mapping import LocalMapping, MappingConfig
from edge.slam.map import Map
from edge.slam.stereo_init import StereoInitializer
from edge.slam.tracking import Tracker
from edge.slam.tracking_types import TrackingConfig, TrackingState
from edge.transforms import invert_T
from tests.edge.slam.synthetic import CAMERA as CAM
from tests.edge.slam.synthetic import make_frame, make_scene


def _project(T: np.ndarray, X: np.ndarray) -> np.ndarray:
    Xc = transform_points(T, X)
    return np.c_[CAM.fx * Xc[:, 0] / Xc[:, 2] + CAM.cx, CAM.fy * Xc[:, 1] / Xc[:, 2] + CAM.cy]


def _with_twins(f: Frame, xy: np.ndarray, desc: np.ndarray) -> Frame:
    """``f`` plus monocular keypoints at ``xy`` (level 0) with descriptors ``desc``."""
    k = f.keypoints
    n = xy.shape[0]
    kps = Keypoints(
        np.vstack([k.xy, xy]).astype(np.float32), np.r_[k.octave, np.zeros(n, np.int32)],
        np.r_[k.angle, np.zeros(n, np.float32)], np.r_[k.response, np.ones(n, np.float32)],
        np.vstack([k.descriptors, desc]),
    )
    return Frame(f.index, f.t_ns, kps, np.r_[f.u_right, np.full(n, np.nan)],
                 np.r_[f.depth_m, np.full(n, np.nan)], f.camera)


def test_a_wrong_match_of_the_motion_model_search_is_replaced_by_the_right_one() -> None:
    """The camera turns at a steady rate, then stops: the motion model predicts every point
    ~6 px too far. Next to that prediction sits a look-alike keypoint (a repeated texture)
    that wins the wide motion-model search; the optimisation rejects those matches. They must
    not stay as outlier labels: at the refined pose the local-map search finds the points'
    own keypoints, and those are the (inlier) labels."""
    scene = make_scene(n_points=2500, seed=41)
    m = Map()
    tr = Tracker(m, StereoInitializer(300), LocalMapping(m, MappingConfig(local_ba=False), None),
                 TrackingConfig())
    poses = [se3_exp(np.array([0, 0, 0, 0, 0.013 * i, 0])) for i in range(8)]
    poses.append(poses[-1])  # the camera stops
    frames = []
    for i, T in enumerate(poses[:-1]):
        f, pid = make_frame(scene, i, T, noise_px=0.05)
        assert tr.track(f).state is TrackingState.OK
        frames.append((f, pid))
    last, last_pid = frames[-1]
    T_pred = poses[-2] @ invert_T(poses[-3]) @ poses[-2]
    f, pid = make_frame(scene, len(poses) - 1, poses[-1], noise_px=0.05)
    # 40 tracked level-0 points of the last frame get a look-alike where they are predicted
    cand = np.flatnonzero((last.point_rows >= 0) & ~last.outlier & (last_pid >= 0)
                          & (last.keypoints.octave == 0))
    cand = cand[np.isin(last_pid[cand], pid)][:40]
    assert cand.shape[0] == 40
    ids = last_pid[cand]
    rows = last.point_rows[cand]
    X = scene.xyz[ids]
    uv_pred, uv_true = _project(T_pred, X), _project(poses[-1], X)
    assert np.all(np.linalg.norm(uv_pred - uv_true, axis=1) > 5.0)
    twin_desc = scene.descriptors[ids].copy()
    twin_desc[:, 0] ^= 1  # one bit from the point's descriptor: closer than its own keypoint
    f = _with_twins(f, uv_pred + 0.3, twin_desc)
    n_real = pid.shape[0]
    r = tr.track(f)
    assert r.state is TrackingState.OK
    assert np.linalg.norm(r.T_world_cam[:3, 3] - invert_T(poses[-1])[:3, 3]) < 2e-3
    # no look-alike keypoint keeps a match, and each point is matched to its own keypoint
    assert (f.point_rows[n_real:] < 0).all()
    own = np.searchsorted(pid[:n_real], ids)  # pid is sorted for the visible points
    assert (pid[own] == ids).all()
    found = f.point_rows[own] == rows
    assert found.mean() > 0.9
    assert not f.outlier[own[found]].any()


def test_reference_keyframe_is_the_one_sharing_most_points_anywhere_in_the_map() -> None:
    """After relocalising in an old part of the map, the reference keyframe comes from there,
    even though it is neither near the previous reference nor among the newest keyframes."""
    from edge.slam.keyframe import KeyFrame

    old_place, new_place = make_scene(n_points=1500, seed=42), make_scene(n_points=1500, seed=43)
    m = Map()
    tr = Tracker(m, StereoInitializer(300), LocalMapping(m, MappingConfig(local_ba=False), None),
                 TrackingConfig())
    kfs = []
    for i in range(8):  # keyframe 0 in the old place, 1..7 in the new one
        f, _ = make_frame(old_place if i == 0 else new_place, 0, np.eye(4), seed=i)
        f.T_cam_world = np.eye(4)
        kf = KeyFrame.from_frame(m.new_keyframe_id(), f)
        m.add_keyframe(kf)
        ok = np.flatnonzero(np.isfinite(kf.depth_m) & (kf.depth_m > 0))
        m.create_stereo_points(kf, ok)
        kfs.append(kf)
    tr.ref_kf = kfs[-1]
    f, _ = make_frame(old_place, 0, np.eye(4), seed=0)  # the same keypoints as keyframe 0's
    f.T_cam_world = np.eye(4)
    f.point_rows[:] = kfs[0].point_rows
    tr._update_reference_keyframe(f)
    assert tr.ref_kf is kfs[0]


def test_state_changes_kept_for_the_summary_are_bounded_but_all_counted(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Repeated losses on a long-running device: the list stops growing, the count does not."""
    from edge.slam import tracking
    from tests.edge.slam.synthetic import trajectory

    monkeypatch.setattr(tracking, "MAX_STATE_CHANGES", 3)
    scene, other = make_scene(seed=44), make_scene(seed=45)
    m = Map()
    tr = Tracker(m, StereoInitializer(300), LocalMapping(m, MappingConfig(local_ba=False), None),
                 TrackingConfig())
    traj = trajectory(3)
    for i, T in enumerate(traj):
        tr.track(make_frame(scene, i, T)[0])
    for k in range(3):  # lost on another view, relocalised on the real one: 2 changes each
        tr.track(make_frame(other, 3 + 2 * k, traj[-1])[0])
        tr.track(make_frame(scene, 4 + 2 * k, traj[-1])[0])
    assert tr.n_state_changes == 1 + 2 * 3
    assert len(tr.state_changes) == 3
    assert "initialised" in tr.state_changes[0][1]
