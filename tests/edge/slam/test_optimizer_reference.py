"""The optimised pose optimiser against its reference (the implementation before issue 10):
the same normal equations, labels and pose on mixed mono/stereo problems with outliers, points
behind the camera and points just in front of it."""

from __future__ import annotations

import numpy as np
import pytest

from edge import jit
from edge.features.types import INV_LEVEL_SIGMA2
from edge.slam.geometry import se3_exp, transform_points
from edge.slam.optimizer import (
    CHI2_MONO,
    CHI2_STEREO,
    PoseObservations,
    _camera_row,
    _normal_equations,
    _normal_equations_kernel,
    optimize_pose,
)
from tests.edge.slam.pose_reference import normal_equations_reference, optimize_pose_reference
from tests.edge.slam.synthetic import CAMERA as CAM


def _problem(seed: int, n: int = 600, behind: int = 0, near: int = 0):
    rng = np.random.default_rng(seed)
    X = rng.uniform([-3, -2, 1], [3, 2, 12], (n, 3))
    T_true = se3_exp(rng.normal(0, [0.05, 0.05, 0.05, 0.02, 0.02, 0.02]))
    Xc = transform_points(T_true, X)
    u = CAM.fx * Xc[:, 0] / Xc[:, 2] + CAM.cx
    v = CAM.fy * Xc[:, 1] / Xc[:, 2] + CAM.cy
    ur = u - CAM.bf / Xc[:, 2]
    uv = np.c_[u, v] + rng.normal(0, 0.7, (n, 2))
    ur = ur + rng.normal(0, 0.7, n)
    ur[rng.random(n) < 0.4] = np.nan  # monocular observations
    moved = rng.random(n) < 0.15
    uv[moved] += rng.normal(0, 15, (int(moved.sum()), 2))
    # points behind the camera and just in front of it (the median-depth test)
    T_inv = np.linalg.inv(T_true)
    if behind:
        X[:behind] = transform_points(T_inv, np.c_[rng.normal(0, 1, (behind, 2)),
                                                   -rng.uniform(0.5, 3, behind)])
    if near:
        X[behind:behind + near] = transform_points(
            T_inv, np.c_[rng.normal(0, 0.01, (near, 2)), rng.uniform(1e-4, 0.03, near)])
    octave = rng.integers(0, 8, n)
    T0 = se3_exp(rng.normal(0, [0.02, 0.02, 0.02, 0.01, 0.01, 0.01])) @ T_true
    return T0, PoseObservations(X, uv, ur, INV_LEVEL_SIGMA2[octave])


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("robust", [True, False])
@pytest.mark.parametrize(("behind", "near"), [(0, 0), (20, 0), (0, 15), (30, 30)])
def test_normal_equations_equal_the_chain_rule_ones(robust: bool, behind: int, near: int,
                                                    compiled: bool) -> None:
    # compiled: the kernel the compiled optimiser sums them with (the depth rule included)
    assert jit.AVAILABLE
    T0, obs = _problem(7 + behind + near, behind=behind, near=near)
    stereo = np.isfinite(obs.u_right)
    th = np.where(stereo, CHI2_STEREO, CHI2_MONO)
    H_ref, g_ref, n_front_ref = normal_equations_reference(T0, obs, stereo,
                                                           th if robust else None, CAM)
    if compiled:
        n = len(obs)
        H, g = np.empty((6, 6)), np.empty(6)
        n_front = _normal_equations_kernel(
            T0, obs.points_world, obs.uv, obs.u_right, stereo, obs.inv_sigma2, th, robust,
            np.ones(n, bool), _camera_row(CAM), H, g, np.empty(n))
    else:
        H, g, n_front = _normal_equations(
            T0, np.ascontiguousarray(obs.points_world.T), np.ascontiguousarray(obs.uv.T),
            obs.u_right, stereo, obs.inv_sigma2, th if robust else None, CAM)
    assert n_front == n_front_ref
    np.testing.assert_allclose(H, H_ref, rtol=1e-12, atol=1e-9 * np.abs(H_ref).max())
    np.testing.assert_allclose(g, g_ref, rtol=1e-12, atol=1e-9 * np.abs(g_ref).max())


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("rounds", [2, 4])
def test_optimize_pose_equals_the_reference(seed: int, rounds: int, compiled: bool,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(jit, "AVAILABLE", compiled)  # False: numpy's loop, numba's twin
    T0, obs = _problem(seed, behind=10 * (seed % 2), near=5 * (seed % 3))
    ref = optimize_pose_reference(T0, obs, CAM, rounds=rounds)
    res = optimize_pose(T0, obs, CAM, rounds=rounds)
    np.testing.assert_array_equal(res.inlier, ref.inlier)
    assert res.n_inliers == ref.n_inliers
    np.testing.assert_allclose(res.T_cam_world, ref.T_cam_world, rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.chi2, ref.chi2, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("n", [1, 2, 7, 50, 51])
def test_the_kernels_median_is_numpys(n: int) -> None:
    from edge.slam.optimizer import _median

    rng = np.random.default_rng(n)
    for values in (rng.normal(size=n), rng.integers(0, 4, n).astype(np.float64)):  # ties too
        assert _median(values.copy()) == np.median(values)
