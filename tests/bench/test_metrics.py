"""Known-answer tests of bench.metrics: association, Umeyama, ATE, rates, penalties, success."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench import metrics
from bench.metrics import MetricError
from edge.trajectory import Trajectory
from edge.transforms import make_T, so3_exp

T0 = 1_700_000_000_000_000_000  # ns
DT = 50_000_000  # 20 Hz


def _traj(t_ns: np.ndarray, positions: np.ndarray, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    T = np.stack([make_T(so3_exp(rng.normal(0, 0.3, 3)), p) for p in positions])
    return Trajectory.from_matrices(np.asarray(t_ns, dtype=np.int64), T)


def _curve(n: int) -> np.ndarray:
    s = np.linspace(0.0, 3.0, n)
    return np.stack([np.cos(s) * 2.0, 0.3 * np.sin(3 * s), np.sin(s) * 1.5 + s], axis=1)


def _times(n: int) -> np.ndarray:
    return T0 + np.arange(n, dtype=np.int64) * DT


def _transform(traj: Trajectory, R: np.ndarray, t: np.ndarray, s: float) -> Trajectory:
    """The whole trajectory seen from another world frame, positions scaled by ``s``."""
    T = traj.matrices()
    T[:, :3, 3] *= s
    G = make_T(R, t)
    return Trajectory.from_matrices(traj.t_ns, G @ T)


# --- association -------------------------------------------------------------------------


def test_association_with_jitter_and_missing_poses() -> None:
    t_gt = _times(10)
    jitter = np.array([3, -4, 2, 0, -1, 4], dtype=np.int64) * 1_000_000  # <= 4 ms
    keep = np.array([0, 2, 3, 5, 8, 9])
    t_est = t_gt[keep] + jitter
    i_gt, i_est = metrics.associate(t_gt, t_est, 10_000_000)
    np.testing.assert_array_equal(i_gt, keep)
    np.testing.assert_array_equal(i_est, np.arange(6))


def test_association_beyond_max_diff_is_unmatched() -> None:
    t_gt = _times(5)
    t_est = t_gt + np.array([0, 10_000_000, 10_000_001, -10_000_001, -10_000_000])
    i_gt, i_est = metrics.associate(t_gt, t_est, 10_000_000)
    np.testing.assert_array_equal(i_gt, [0, 1, 4])  # |dt| == max_diff matches, as evo
    np.testing.assert_array_equal(i_est, [0, 1, 4])


def test_association_is_one_to_one_and_keeps_the_closer() -> None:
    # est (short) at 2 and 6 ms both nearest to gt 5 ms: the closer (6 ms) keeps it
    t_gt = np.array([5_000_000, 50_000_000, 90_000_000], dtype=np.int64)
    t_est = np.array([2_000_000, 6_000_000], dtype=np.int64)
    i_gt, i_est = metrics.associate(t_gt, t_est, 10_000_000)
    np.testing.assert_array_equal(i_gt, [0])
    np.testing.assert_array_equal(i_est, [1])
    # est (short) at 4 and 6 ms both nearest to gt 5 ms; the 4 ms one is as close: earlier wins
    t_gt2 = np.array([5_000_000, 50_000_000, 90_000_000], dtype=np.int64)
    t_est2 = np.array([4_000_000, 6_000_000], dtype=np.int64)
    i_gt, i_est = metrics.associate(t_gt2, t_est2, 10_000_000)
    np.testing.assert_array_equal(i_gt, [0])
    np.testing.assert_array_equal(i_est, [0])


def test_association_tie_takes_the_earlier_stamp() -> None:
    t_gt = np.array([0, 10_000_000, 20_000_000], dtype=np.int64)
    t_est = np.array([5_000_000], dtype=np.int64)
    i_gt, i_est = metrics.associate(t_gt, t_est, 10_000_000)
    assert (i_gt.tolist(), i_est.tolist()) == ([0], [0])


def test_association_of_empty_lists() -> None:
    i_gt, i_est = metrics.associate(np.zeros(0, np.int64), _times(3), 10)
    assert i_gt.size == 0 and i_est.size == 0


# --- alignment and ATE -------------------------------------------------------------------


def test_umeyama_recovers_a_known_sim3() -> None:
    src = _curve(40)
    R = so3_exp(np.array([0.3, -1.2, 0.7]))
    t = np.array([4.0, -2.0, 0.5])
    dst = 2.5 * src @ R.T + t
    a = metrics.umeyama(src, dst, with_scale=True)
    np.testing.assert_allclose(a.R, R, atol=1e-12)
    np.testing.assert_allclose(a.t, t, atol=1e-12)
    assert a.scale == pytest.approx(2.5, abs=1e-12)
    b = metrics.umeyama(src, src @ R.T + t, with_scale=False)
    np.testing.assert_allclose(b.R, R, atol=1e-12)
    assert b.scale == 1.0


def test_umeyama_never_returns_a_reflection() -> None:
    src = _curve(30)
    dst = src * np.array([1.0, 1.0, -1.0])  # a mirror image
    R = metrics.umeyama(src, dst, with_scale=False).R
    assert np.linalg.det(R) == pytest.approx(1.0)


@pytest.mark.parametrize(("align", "scale"), [("se3", 1.0), ("sim3", 0.37)])
def test_transformed_trajectory_aligns_back_to_zero(align: str, scale: float) -> None:
    gt = _traj(_times(50), _curve(50))
    est = _transform(gt, so3_exp(np.array([1.0, 2.0, -0.5])), np.array([10.0, -3.0, 7.0]), scale)
    res = metrics.ate_rmse(gt, est, align=align)
    assert res.rmse_m < 1e-9
    assert res.n_matched == 50
    assert res.alignment.scale == pytest.approx(1.0 / scale, rel=1e-9)


def test_scaled_trajectory_is_not_zero_under_se3() -> None:
    gt = _traj(_times(50), _curve(50))
    est = _transform(gt, np.eye(3), np.zeros(3), 0.5)
    assert metrics.ate_rmse(gt, est, align="se3").rmse_m > 0.1


def test_constant_offset_gives_its_length_without_alignment_and_zero_with() -> None:
    gt = _traj(_times(30), _curve(30))
    est = Trajectory(gt.t_ns, gt.positions + np.array([0.03, -0.04, 0.0]), gt.quats_xyzw)
    assert metrics.ate_rmse(gt, est, align="none").rmse_m == pytest.approx(0.05, abs=1e-12)
    assert metrics.ate_rmse(gt, est, align="se3").rmse_m < 1e-12


def test_known_per_pose_errors_give_their_rmse() -> None:
    gt = _traj(_times(4), _curve(4))
    err = np.array([[3.0, 0, 0], [0, 4.0, 0], [0, 0, 0], [0, 0, 12.0]])
    est = Trajectory(gt.t_ns, gt.positions + err, gt.quats_xyzw)
    res = metrics.ate_rmse(gt, est, align="none")
    assert res.rmse_m == pytest.approx(math.sqrt((9 + 16 + 0 + 144) / 4), abs=1e-12)
    np.testing.assert_allclose(res.errors_m, [3, 4, 0, 12], atol=1e-12)


def test_ate_uses_only_associated_poses() -> None:
    gt = _traj(_times(20), _curve(20))
    keep = np.arange(0, 20, 3)
    off = np.zeros((20, 3))
    off[1] = 5.0  # pose 1 is not in the estimate: its error must not count
    est = Trajectory(gt.t_ns[keep] + 2_000_000, (gt.positions + off)[keep], gt.quats_xyzw[keep])
    res = metrics.ate_rmse(gt, est, align="none")
    assert res.n_matched == keep.size
    assert res.rmse_m < 1e-12


def test_too_few_or_no_associated_poses_raise() -> None:
    gt = _traj(_times(10), _curve(10))
    far = Trajectory(gt.t_ns + 20_000_000, gt.positions, gt.quats_xyzw)
    with pytest.raises(MetricError, match=r"no pose is within 0\.01 s"):
        metrics.ate_rmse(gt, far)
    two = Trajectory(gt.t_ns[:2], gt.positions[:2], gt.quats_xyzw[:2])
    with pytest.raises(MetricError, match=r"only 2 poses associated"):
        metrics.ate_rmse(gt, two, align="se3")
    assert metrics.ate_rmse(gt, two, align="none", min_poses=1).rmse_m == 0.0
    with pytest.raises(MetricError, match="unknown alignment"):
        metrics.ate_rmse(gt, gt, align="sim2")


def test_static_ground_truth_se3_is_the_spread_and_sim3_is_refused() -> None:
    n = 6
    gt = _traj(_times(n), np.tile([1.0, 2.0, 3.0], (n, 1)))
    wobble = np.array([[0.1, 0, 0], [-0.1, 0, 0]] * 3)  # spread about the centroid: 0.1 m
    est = Trajectory(gt.t_ns, gt.positions + wobble + 5.0, gt.quats_xyzw)
    res = metrics.ate_rmse(gt, est, align="se3")
    assert res.degenerate
    assert res.rmse_m == pytest.approx(0.1, abs=1e-12)
    with pytest.raises(MetricError, match="ground truth does not move") as info:
        metrics.ate_rmse(gt, est, align="sim3")
    assert info.value.subject == "gt"
    moving = _traj(_times(n), _curve(n))
    with pytest.raises(MetricError, match="estimate does not move"):
        metrics.ate_rmse(moving, gt, align="sim3")


# --- path, tracking, success -------------------------------------------------------------


def test_path_length_and_max_displacement() -> None:
    p = np.array([[0.0, 0, 0], [3, 4, 0], [3, 4, 12], [0, 0, 0]])
    assert metrics.path_length(p) == pytest.approx(5 + 12 + 13)
    assert metrics.max_displacement(p) == pytest.approx(13.0)
    assert metrics.path_length(p[:1]) == 0.0
    assert metrics.max_displacement(np.zeros((0, 3))) == 0.0


def test_tracking_rate_counts_frames_with_a_pose() -> None:
    frames = _times(10)
    poses = frames[[0, 1, 2, 5, 6]] + 1_000_000
    n = metrics.count_tracked(frames, poses, 10_000_000)
    assert n == 5
    assert metrics.tracking_rate(n, 10) == 0.5
    assert metrics.tracking_rate(12, 10) == 1.0
    with pytest.raises(MetricError):
        metrics.tracking_rate(0, 0)


@pytest.mark.parametrize(
    ("ate", "rate", "r_gt", "expected"),
    [
        (0.05, 0.80, 0.90, True),
        (0.05, 0.75, 0.90, True),  # exactly r_gt - 15 %
        (0.05, 0.74, 0.90, False),
        (0.10, 1.00, 1.00, False),  # ATE must be strictly below 10 cm
        (0.099, 1.00, 1.00, True),
        (None, 1.00, 1.00, False),
        (float("nan"), 1.00, 1.00, False),
    ],
)
def test_success_on_a_moving_camera(
    ate: float | None, rate: float, r_gt: float, expected: bool
) -> None:
    assert metrics.run_succeeds(ate, rate, r_gt) is expected


def test_success_on_a_static_camera_is_no_fake_motion() -> None:
    ok = metrics.run_succeeds(0.5, 1.0, 1.0, static_camera=True, max_displacement_m=0.02)
    assert ok  # the ATE value itself does not decide on a static camera
    assert not metrics.run_succeeds(0.01, 1.0, 1.0, static_camera=True, max_displacement_m=0.12)
    assert not metrics.run_succeeds(0.01, 0.8, 1.0, static_camera=True, max_displacement_m=0.0)
    assert not metrics.run_succeeds(None, 1.0, 1.0, static_camera=True, max_displacement_m=0.0)


def test_median_and_success_rate() -> None:
    assert metrics.median_or_none([0.3, None, 0.1, 0.2]) == pytest.approx(0.2)
    assert metrics.median_or_none([None, None]) is None
    assert metrics.success_rate([True, False, True, True]) == 0.75
    assert metrics.success_rate([]) is None


def test_penalized_ate_hand_computed() -> None:
    ates: dict[str, list[float | None]] = {
        "A": [0.10, 0.20, None],  # median 0.15; the invalid run -> 1.1 * max(B, C) = 1.1 * 0.06
        "B": [0.05, 0.07],  # median 0.06; nothing to penalize
        "C": [None, None],  # no ATE: both runs -> 1.1 * max(A, B) = 1.1 * 0.15
    }
    out = metrics.penalized_ates(ates, tau=0.1)
    assert out["A"] == pytest.approx(0.10)  # median of 0.10, 0.20, 0.066
    assert out["B"] == pytest.approx(0.06)
    assert out["C"] == pytest.approx(0.165)
    assert metrics.penalty_ate({"A": 0.15, "B": 0.06, "C": None}, "A") == pytest.approx(0.066)


def test_penalized_ate_undefined_without_another_valid_method() -> None:
    out = metrics.penalized_ates({"A": [None, 0.02], "B": [None]}, tau=0.1)
    assert out["A"] is None  # its own ATE does not count as a penalty
    assert out["B"] == pytest.approx(0.022)
    assert metrics.penalized_ates({"A": []})["A"] is None
