"""Pure geometry for the SLAM: rigid motions, projection, triangulation.

Conventions: ``T_cam_world`` (4x4 float64) maps world points into the camera frame (x right,
y down, z forward). A stereo observation is ``(u, v, u_right)`` in the rectified pair, with
``u_right = u - bf / z``. Every function is vectorised over points and has no side effects.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from edge.transforms import so3_exp

F64 = NDArray[np.float64]


def skew(w: F64) -> F64:
    """``(3, 3)`` cross-product matrix of a 3-vector, or ``(n, 3, 3)`` for ``(n, 3)``."""
    w = np.asarray(w, dtype=np.float64)
    out = np.zeros((*w.shape[:-1], 3, 3))
    out[..., 0, 1] = -w[..., 2]
    out[..., 0, 2] = w[..., 1]
    out[..., 1, 0] = w[..., 2]
    out[..., 1, 2] = -w[..., 0]
    out[..., 2, 0] = -w[..., 1]
    out[..., 2, 1] = w[..., 0]
    return out


def se3_exp(xi: F64) -> F64:
    """4x4 rigid motion of the twist ``xi = (rho, phi)`` (translation part first, then rotation).

    A left perturbation ``T <- se3_exp(xi) @ T`` moves a camera-frame point ``X`` to
    ``X + rho + phi x X`` to first order, which is what the Jacobians below assume.
    """
    xi = np.asarray(xi, dtype=np.float64).reshape(6)
    rho, phi = xi[:3], xi[3:]
    theta = float(np.linalg.norm(phi))
    R = so3_exp(phi)
    W = skew(phi)
    if theta < 1e-10:
        V = np.eye(3) + 0.5 * W
    else:
        V = (
            np.eye(3)
            + (1.0 - np.cos(theta)) / theta**2 * W
            + (theta - np.sin(theta)) / theta**3 * (W @ W)
        )
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = V @ rho
    return T


def orthonormalize(T: F64) -> F64:
    """The rigid transform nearest to ``T``: its rotation block projected onto SO(3) (SVD).

    Products of poses drift off SO(3) by rounding; a velocity model multiplies that drift
    every frame, so every pose that feeds a prediction passes through here.
    """
    U, _, Vt = np.linalg.svd(T[:3, :3])
    R = U @ Vt
    if np.linalg.det(R) < 0:
        R = U @ np.diag([1.0, 1.0, -1.0]) @ Vt
    out = np.array(T, dtype=np.float64, copy=True)
    out[:3, :3] = R
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


def interpolate_pose(T0: F64, T1: F64, alpha: float) -> F64:
    """The rigid motion ``alpha`` of the way from ``T0`` to ``T1`` (rotation by slerp, translation
    of the camera centre linearly); both are ``T_cam_world``."""
    from scipy.spatial.transform import Rotation, Slerp

    rots = Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]]))
    R = Slerp([0.0, 1.0], rots)([alpha]).as_matrix()[0]
    c0 = -T0[:3, :3].T @ T0[:3, 3]
    c1 = -T1[:3, :3].T @ T1[:3, 3]
    c = (1.0 - alpha) * c0 + alpha * c1
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ c
    return T


def transform_points(T: F64, X: F64) -> F64:
    """Apply the 4x4 transform ``T`` to ``(n, 3)`` points."""
    return np.asarray(X, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]


def project(
    X_cam: F64, fx: float, fy: float, cx: float, cy: float
) -> tuple[F64, NDArray[np.bool_]]:
    """Pinhole projection of ``(n, 3)`` camera-frame points.

    Returns ``(uv (n, 2), in_front (n,) bool)``; ``uv`` of points with ``z <= 1e-6`` is NaN.
    """
    z = X_cam[:, 2]
    in_front = z > 1e-6
    inv_z = np.where(in_front, 1.0 / np.where(in_front, z, 1.0), np.nan)
    uv = np.empty((X_cam.shape[0], 2))
    uv[:, 0] = fx * X_cam[:, 0] * inv_z + cx
    uv[:, 1] = fy * X_cam[:, 1] * inv_z + cy
    return uv, in_front


def triangulate_dlt(P1: F64, P2: F64, uv1: F64, uv2: F64) -> F64:
    """Linear (DLT) triangulation of ``n`` correspondences seen by two 3x4 projection matrices.

    ``P = K @ T_cam_world[:3]``; ``uv1``, ``uv2`` are ``(n, 2)`` pixels. Returns ``(n, 3)`` world
    points (NaN where the solution is at infinity).
    """
    uv1 = np.asarray(uv1, dtype=np.float64)
    uv2 = np.asarray(uv2, dtype=np.float64)
    n = uv1.shape[0]
    A = np.empty((n, 4, 4))
    A[:, 0] = uv1[:, :1] * P1[2] - P1[0]
    A[:, 1] = uv1[:, 1:2] * P1[2] - P1[1]
    A[:, 2] = uv2[:, :1] * P2[2] - P2[0]
    A[:, 3] = uv2[:, 1:2] * P2[2] - P2[1]
    if n == 0:
        return np.zeros((0, 3))
    _, _, vt = np.linalg.svd(A)
    Xh = vt[:, -1, :]
    w = Xh[:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        X = Xh[:, :3] / w[:, None]
    X[np.abs(w) < 1e-12] = np.nan
    return X


def backproject_stereo(
    uv: F64, depth_m: F64, T_world_cam: F64, *, fx: float, fy: float, cx: float, cy: float
) -> F64:
    """World points ``(n, 3)`` of pixels ``uv (n, 2)`` with metric depth ``depth_m (n,)``."""
    z = np.asarray(depth_m, dtype=np.float64)
    X = np.empty((z.shape[0], 3))
    X[:, 0] = (uv[:, 0] - cx) * z / fx
    X[:, 1] = (uv[:, 1] - cy) * z / fy
    X[:, 2] = z
    return transform_points(T_world_cam, X)


def fundamental_from_poses(T1_cw: F64, T2_cw: F64, K: F64) -> F64:
    """Fundamental matrix ``F`` with ``x2^T F x1 = 0`` for pixels of camera 1 and camera 2."""
    T21 = T2_cw @ np.linalg.inv(T1_cw)
    R, t = T21[:3, :3], T21[:3, 3]
    Kinv = np.linalg.inv(K)
    E = skew(t) @ R
    return Kinv.T @ E @ Kinv
