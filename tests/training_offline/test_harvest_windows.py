"""Harvest merging and the sliding-window outlier score, on data whose answer is known."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.training_offline.synthetic import H, K, W, consensus_scene, log_frame
from training_offline.harvest import (
    HarvestError,
    check_initialised,
    default_min_runs,
    harvest_features,
    merge_runs,
    slam_command,
)
from training_offline.windows import (
    WindowParams,
    rotation_homography,
    score_windows,
    warp_points,
    window_grid,
)


def test_merge_drops_rare_locations_and_votes_labels() -> None:
    T = np.eye(4)
    common = np.array([[100.0, 100.0], [200.0, 50.0]])
    runs = []
    for r in range(3):
        xy = common.copy()
        inl = np.array([True, r != 0])  # point 2: outlier in 1 of 3 runs -> inlier
        if r == 0:  # a location only run 0 saw: dropped with min_runs = 2
            xy = np.vstack([xy, [[400.0, 300.0]]])
            inl = np.r_[inl, False]
        runs.append([log_frame(0, xy + 0.3 * r, inl, T), log_frame(1, xy, inl, None)])
    hv = merge_runs(runs, K, W, H, min_runs=default_min_runs(3), grid_px=4.0)
    xy0, in0 = hv.points(0)
    assert xy0.shape == (2, 2)
    assert np.allclose(xy0[np.argsort(xy0[:, 0])], common + 0.3, atol=0.01)
    assert in0.all()
    assert hv.tracked().tolist() == [True, False]
    assert default_min_runs(5) == 3 and default_min_runs(1) == 1


def test_outlier_majority_and_reference_run() -> None:
    xy = np.array([[50.0, 50.0]])
    T1 = np.eye(4)
    T1[0, 3] = 1.0
    runs = [[log_frame(0, xy, np.array([False]), None), log_frame(1, xy, np.array([False]), None)],
            [log_frame(0, xy, np.array([False]), T1), log_frame(1, xy, np.array([True]), T1)]]
    hv = merge_runs(runs, K, W, H, min_runs=1, grid_px=4.0)
    assert not hv.points(0)[1][0]  # both runs: outlier
    assert not hv.points(1)[1][0]  # a tie counts as an outlier
    assert np.allclose(hv.T_world_cam[0], T1)  # the run that tracked frames gives the poses


def test_never_initialised_is_one_clear_error() -> None:
    runs = [[log_frame(i, np.zeros((0, 2)), np.zeros(0, bool), None) for i in range(3)]]
    with pytest.raises(HarvestError, match="never initialised in 1 run"):
        check_initialised(runs, Path("rec"))


def test_harvest_budget_scales_with_the_image_and_reaches_the_slam() -> None:
    assert harvest_features(752, 480, 2.0) == 2400  # the runtime's 1200 at 752x480, twice
    assert harvest_features(1280, 720, 1.0) == 3064
    cmd = slam_command(Path("rec"), Path("run0.olog"), 2400)
    assert cmd[cmd.index("--features") + 1] == "2400"
    assert "--features" not in slam_command(Path("rec"), Path("run0.olog"))


def test_denser_harvest_labels_more_of_a_small_object(tmp_path: Path) -> None:
    """easy_dragon's dragon (about 3,000 px of 360,000): the runtime's budget labels a handful
    of matches on it, twice the budget several times more (what lets its windows fire)."""
    import subprocess

    from bench.trainer_eval import ground_truth
    from edge.mask.filter import dynamic_at
    from edge.record.outlier_log import OutlierLogReader

    rec = Path(__file__).resolve().parents[2] / "recordings" / "easy_dragon"
    gt, _, _ = ground_truth(rec)
    on_dragon = {}
    for features in (None, harvest_features(752, 480, 2.0)):
        log = tmp_path / f"{features}.olog"
        cmd = [*slam_command(rec, log, features), "--max-frames", "24", "--sync-mapping"]
        subprocess.run(cmd, check=True, capture_output=True)
        n = 0
        for f in OutlierLogReader(log):
            g = gt[f.frame_index]
            if f.frame_index >= 12 and g is not None and f.entries.size:
                n += int(dynamic_at(f.xy, g).sum())
        on_dragon[features] = n
    assert on_dragon[2400] >= 2 * on_dragon[None] > 0, on_dragon


def test_window_grid_scales_with_width() -> None:
    p = WindowParams()
    assert p.scaled(1280) == ([100, 200, 300, 400], 50)
    sizes, stride = p.scaled(640)
    assert sizes == [50, 100, 150, 200] and stride == 25
    win = window_grid(640, 360, p)
    assert (win[:, 2] <= 640).all() and (win[:, 3] <= 360).all()
    assert ((win[:, 2] - win[:, 0]) == (win[:, 3] - win[:, 1])).all()
    # the last column and row of windows touch the border
    assert (win[:, 2] == 640).any() and (win[:, 3] == 360).any()


def test_rotation_homography_carries_points_between_frames() -> None:
    from tests.training_offline.synthetic import project, rotating_poses

    T = rotating_poses(5, 2.0)
    d = np.array([[0.1, 0.05, 1.0], [-0.2, 0.1, 1.0]])
    p0, p4 = project(T[0], d), project(T[4], d)
    assert np.allclose(warp_points(rotation_homography(K, T[4, :3, :3], T[0, :3, :3]), p0), p4)


@pytest.mark.parametrize("deg", [0.0, 1.5])
def test_windows_fire_at_the_onset_on_the_object_only(deg: float) -> None:
    box = (400, 120, 470, 190)
    hv, moving = consensus_scene(onset=20, deg_per_frame=deg, box=box)
    s = score_windows(hv, WindowParams(), moving)
    dyn = s.dynamic()
    assert len(dyn) > 0
    frames = set(dyn[:, 0].tolist())
    assert min(frames) >= 20 and min(frames) <= 22
    # every fired window overlaps where the object is on that frame
    from tests.training_offline.synthetic import project, rotating_poses

    T = rotating_poses(40, deg)
    Ki = np.linalg.inv(K)
    centre = np.array([[(box[0] + box[2]) / 2, (box[1] + box[3]) / 2, 1.0]]) @ Ki.T
    for f, x0, y0, x1, y1 in dyn:
        cx, cy = project(T[f], centre)[0]
        assert x0 - 80 <= cx <= x1 + 80 and y0 - 80 <= cy <= y1 + 80
    assert s.min_S[20] < 0.15


@pytest.mark.parametrize("deg", [0.0, 1.5])
def test_no_window_fires_on_a_static_scene(deg: float) -> None:
    hv, moving = consensus_scene(onset=None, deg_per_frame=deg, bg_outlier_rate=0.1)
    s = score_windows(hv, WindowParams(), moving)
    assert len(s.dynamic()) == 0
    # the filters are what keeps it quiet: without the motion check and the minimum counts,
    # the raw score fires on random background outliers
    raw = score_windows(hv, WindowParams(min_outliers_now=1, min_inliers_before=1))
    assert len(raw.dynamic()) > 0
