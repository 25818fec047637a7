"""edge.transforms: quaternion <-> rotation, rigid inverse and the SO(3) exponential."""

from __future__ import annotations

import math

import numpy as np

from edge.transforms import (
    invert_T,
    make_T,
    quat_xyzw_to_rotation,
    rotation_to_quat_xyzw,
    so3_exp,
)


def test_known_quaternions() -> None:
    # 90 degrees about z: x -> y
    q = np.array([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)])
    np.testing.assert_allclose(quat_xyzw_to_rotation(q) @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)
    np.testing.assert_allclose(rotation_to_quat_xyzw(np.eye(3)), [0, 0, 0, 1.0])
    # 180 degrees about x: the w = 0 branch
    R = np.diag([1.0, -1.0, -1.0])
    q180 = rotation_to_quat_xyzw(R)
    assert abs(abs(q180[0]) - 1.0) < 1e-12
    np.testing.assert_allclose(quat_xyzw_to_rotation(q180), R, atol=1e-12)


def test_round_trip_over_many_rotations_including_near_pi() -> None:
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, math.pi, 150), math.pi - rng.uniform(0, 1e-6, 50)])
    Rs = np.stack([so3_exp(a * w) for a, w in zip(angles, axes, strict=True)])
    q = rotation_to_quat_xyzw(Rs)
    assert np.all(q[:, 3] >= 0.0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(quat_xyzw_to_rotation(q), Rs, atol=1e-9)


def test_so3_exp_matches_rodrigues_and_is_a_rotation() -> None:
    R = so3_exp(np.array([0.0, 0.0, math.pi / 2]))
    np.testing.assert_allclose(R @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)
    R2 = so3_exp(np.array([0.3, -0.4, 1.2]))
    np.testing.assert_allclose(R2 @ R2.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R2) - 1.0) < 1e-12
    np.testing.assert_allclose(so3_exp(np.zeros(3)), np.eye(3))


def test_invert_T() -> None:
    T = make_T(so3_exp(np.array([0.1, 0.2, -0.3])), np.array([1.0, -2.0, 3.0]))
    np.testing.assert_allclose(invert_T(T) @ T, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(T @ invert_T(T), np.eye(4), atol=1e-12)
