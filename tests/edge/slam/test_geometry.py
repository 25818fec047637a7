"""Rigid-motion helpers of the SLAM."""

from __future__ import annotations

import numpy as np

from edge.slam.geometry import (
    backproject_stereo,
    interpolate_pose,
    orthonormalize,
    project,
    se3_exp,
    transform_points,
)
from edge.transforms import invert_T


def test_se3_exp_is_a_rigid_motion_with_the_right_first_order() -> None:
    xi = np.array([0.1, -0.2, 0.3, 0.4, -0.1, 0.2])
    T = se3_exp(xi)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(T[:3, :3]) - 1) < 1e-12
    eps = 1e-7
    X = np.array([[1.0, 2.0, 3.0]])
    d = (transform_points(se3_exp(eps * xi), X) - X) / eps
    np.testing.assert_allclose(d[0], xi[:3] + np.cross(xi[3:], X[0]), atol=1e-5)
    np.testing.assert_allclose(se3_exp(xi) @ se3_exp(-xi), np.eye(4), atol=1e-12)


def test_orthonormalize_repairs_drift_and_keeps_good_poses() -> None:
    T = se3_exp(np.array([0.3, 0.1, -0.2, 0.2, 0.1, -0.3]))
    np.testing.assert_allclose(orthonormalize(T), T, atol=1e-12)
    bad = T.copy()
    bad[:3, :3] *= 1.01
    fixed = orthonormalize(bad)
    np.testing.assert_allclose(fixed[:3, :3] @ fixed[:3, :3].T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(fixed[:3, :3], T[:3, :3], atol=1e-9)


def test_interpolate_pose_ends_and_middle() -> None:
    T0 = np.eye(4)
    T1 = se3_exp(np.array([0.0, 0.0, 0.0, 0.0, 0.4, 0.0]))
    T1[:3, 3] = -T1[:3, :3] @ np.array([1.0, 0.0, 0.0])  # camera centre at x = 1
    np.testing.assert_allclose(interpolate_pose(T0, T1, 0.0), T0, atol=1e-12)
    np.testing.assert_allclose(interpolate_pose(T0, T1, 1.0), T1, atol=1e-12)
    mid = interpolate_pose(T0, T1, 0.5)
    np.testing.assert_allclose(invert_T(mid)[:3, 3], [0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(mid[:3, :3], se3_exp(np.r_[0, 0, 0, 0, 0.2, 0])[:3, :3],
                               atol=1e-12)


def test_backprojection_inverts_projection() -> None:
    rng = np.random.default_rng(0)
    T_wc = se3_exp(np.array([0.5, -0.2, 0.1, 0.1, 0.2, -0.1]))
    Xw = rng.uniform([-2, -1, 3], [2, 1, 9], (50, 3)) @ T_wc[:3, :3].T + T_wc[:3, 3]
    Xc = transform_points(invert_T(T_wc), Xw)
    uv, front = project(Xc, 458.0, 457.0, 376.0, 240.0)
    assert front.all()
    back = backproject_stereo(uv, Xc[:, 2], T_wc, fx=458.0, fy=457.0, cx=376.0, cy=240.0)
    np.testing.assert_allclose(back, Xw, atol=1e-9)
