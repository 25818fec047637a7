"""Pose-only optimisation: exact recovery on clean data, exact inlier/outlier labels."""

from __future__ import annotations

import numpy as np
import pytest

from edge.slam.geometry import se3_exp, transform_points
from edge.slam.optimizer import CHI2_MONO, CHI2_STEREO, PoseObservations, edge_chi2, optimize_pose
from edge.transforms import invert_T
from tests.edge.slam.synthetic import CAMERA as CAM


def _observe(T, X, rng, noise=0.0, stereo_every=1):
    Xc = transform_points(T, X)
    u = CAM.fx * Xc[:, 0] / Xc[:, 2] + CAM.cx
    v = CAM.fy * Xc[:, 1] / Xc[:, 2] + CAM.cy
    ur = u - CAM.bf / Xc[:, 2]
    n = X.shape[0]
    uv = np.c_[u, v] + rng.normal(0, noise, (n, 2)) if noise else np.c_[u, v]
    ur = ur + (rng.normal(0, noise, n) if noise else 0.0)
    mono = np.arange(n) % stereo_every != 0
    ur[mono] = np.nan
    return uv, ur


@pytest.mark.parametrize("stereo_every", [1, 3, 10**9])
def test_recovers_pose_from_clean_observations(stereo_every: int) -> None:
    rng = np.random.default_rng(3)
    X = rng.uniform([-3, -2, 2], [3, 2, 10], (400, 3))
    T_true = se3_exp(np.array([0.05, -0.02, 0.1, 0.01, -0.02, 0.015]))
    uv, ur = _observe(T_true, X, rng, stereo_every=stereo_every)
    obs = PoseObservations(X, uv, ur, np.ones(400))
    res = optimize_pose(np.eye(4), obs, CAM)
    np.testing.assert_allclose(res.T_cam_world, T_true, atol=1e-7)
    assert res.inlier.all()
    assert res.n_inliers == 400


def test_known_displaced_subset_is_labelled_outlier_and_the_rest_inlier() -> None:
    rng = np.random.default_rng(4)
    n = 800
    X = rng.uniform([-3, -2, 2], [3, 2, 10], (n, 3))
    T_true = se3_exp(np.array([0.1, 0.0, -0.05, 0.0, 0.03, 0.0]))
    uv, ur = _observe(T_true, X, rng, noise=0.1, stereo_every=2)
    moved = np.zeros(n, bool)
    moved[rng.choice(n, 160, replace=False)] = True
    uv[moved, 0] += 12.0  # an object that moved 12 px to the right
    ur[moved] += 12.0
    obs = PoseObservations(X, uv, ur, np.ones(n))
    res = optimize_pose(se3_exp(np.array([0.02, 0.01, 0.0, 0.0, 0.0, 0.01])) @ T_true, obs, CAM)
    np.testing.assert_array_equal(res.inlier, ~moved)
    assert np.abs(res.T_cam_world - T_true).max() < 1e-3


def test_outlier_can_come_back_as_inlier() -> None:
    """A bad initial guess makes good matches fail the first test; later rounds re-test them."""
    rng = np.random.default_rng(5)
    X = rng.uniform([-3, -2, 2], [3, 2, 10], (300, 3))
    T_true = se3_exp(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    uv, ur = _observe(T_true, X, rng, stereo_every=1)
    obs = PoseObservations(X, uv, ur, np.ones(300))
    T0 = se3_exp(np.array([0.08, 0.0, 0.0, 0.0, 0.0, 0.0]))
    chi2_0, _ = edge_chi2(T0, obs, CAM)
    assert (chi2_0 > CHI2_STEREO).sum() > 100  # most start as outliers
    res = optimize_pose(T0, obs, CAM)
    assert res.inlier.all()


def test_thresholds_are_the_chi2_quantiles_per_kind() -> None:
    """An error of chi2 ~6.6 fails a mono edge (5.991) and passes a stereo one (7.815)."""
    rng = np.random.default_rng(6)
    X = rng.uniform([-3, -2, 2], [3, 2, 10], (400, 3))
    T = np.eye(4)
    uv, ur = _observe(T, X, rng, stereo_every=2)
    stereo = np.isfinite(ur)
    probe_mono = int(np.flatnonzero(~stereo)[0])
    probe_st = int(np.flatnonzero(stereo)[0])
    uv[[probe_mono, probe_st], 1] += np.sqrt(6.6)  # vertical: the same error for u_right-free v
    obs = PoseObservations(X, uv, ur, np.ones(400))
    res = optimize_pose(T, obs, CAM)
    assert CHI2_MONO < res.chi2[probe_mono] < CHI2_STEREO
    assert CHI2_MONO < res.chi2[probe_st] < CHI2_STEREO
    assert not res.inlier[probe_mono]
    assert res.inlier[probe_st]
    np.testing.assert_array_equal(res.inlier, res.chi2 <= np.where(stereo, CHI2_STEREO, CHI2_MONO))


def test_point_behind_camera_is_outlier() -> None:
    rng = np.random.default_rng(7)
    X = rng.uniform([-3, -2, 2], [3, 2, 10], (100, 3))
    uv, ur = _observe(np.eye(4), X, rng)
    X[0] = [0.0, 0.0, -5.0]
    res = optimize_pose(np.eye(4), PoseObservations(X, uv, ur, np.ones(100)), CAM)
    assert not res.inlier[0]
    assert res.inlier[1:].all()


def test_too_few_matches_leave_the_pose_unchanged() -> None:
    rng = np.random.default_rng(8)
    X = rng.uniform([-3, -2, 2], [3, 2, 10], (5, 3))
    uv, ur = _observe(np.eye(4), X, rng)
    T0 = se3_exp(np.array([0.01, 0, 0, 0, 0, 0]))
    res = optimize_pose(T0, PoseObservations(X, uv, ur, np.ones(5)), CAM)
    np.testing.assert_array_equal(res.T_cam_world, T0)


@pytest.mark.parametrize("seed", [37, 135, 152])
def test_point_behind_camera_does_not_wreck_a_perturbed_start(seed: int) -> None:
    """One match in 200 whose point lies behind the camera, a 3 cm initial error: the pose is
    still recovered and only that match is an outlier. (Its Jacobian at a clamped depth used
    to dominate the normal equations: these seeds ended with 0-9 inliers, 2-38 cm off.)"""
    rng = np.random.default_rng(seed)
    X = rng.uniform([-3, -2, 2], [3, 2, 10], (200, 3))
    T_true = se3_exp(rng.normal(0, 0.05, 6))
    uv, ur = _observe(T_true, X, rng, noise=0.5, stereo_every=[1, 3, 10**9][seed % 3])
    X_cam = rng.uniform([-3, -2, -10], [3, 2, 0], 3) * [1, 1, 10 ** rng.uniform(-4, 0)]
    T_wc = invert_T(T_true)
    X[17] = T_wc[:3, :3] @ X_cam + T_wc[:3, 3]
    d = rng.normal(0, 1, 3)
    T0 = se3_exp(np.r_[0.03 * d / np.linalg.norm(d), rng.normal(0, 0.005, 3)]) @ T_true
    res = optimize_pose(T0, PoseObservations(X, uv, ur, np.ones(200)), CAM)
    assert not res.inlier[17]
    assert res.inlier.sum() >= 190
    assert np.linalg.norm(res.T_cam_world[:3, 3] - T_true[:3, 3]) < 3e-3
