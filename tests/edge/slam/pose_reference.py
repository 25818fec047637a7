"""The pose optimiser as it was before issue 10's rewrite of its inner loop: the reference the
optimised :func:`edge.slam.optimizer.optimize_pose` must reproduce (same labels, same pose to
rounding). Jacobians by the chain rule ``de/dXc @ dXc/dxi`` on ``(n, 3, 6)`` arrays."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from edge.slam.geometry import orthonormalize, se3_exp
from edge.slam.optimizer import (
    CHI2_MONO,
    CHI2_STEREO,
    ITERATIONS,
    MIN_DEPTH_M,
    MIN_DEPTH_OF_MEDIAN,
    MIN_EDGES,
    ROUNDS,
    PoseObservations,
    PoseResult,
    edge_chi2,
)
from edge.types import RectifiedCamera

F64 = NDArray[np.float64]


def residuals_and_jacobian(
    T: F64, obs: PoseObservations, stereo: NDArray[np.bool_], cam: RectifiedCamera
) -> tuple[F64, F64, NDArray[np.bool_]]:
    """Residuals ``e = obs - proj`` ``(n, 3)`` (third row 0 for mono), ``de/dxi`` ``(n, 3, 6)``
    and ``front`` ``(n,)``: the point is in front of the camera. Rows of points not in front
    are zero (in ``e`` and ``J``), so they add nothing to the normal equations; "in front"
    here also asks for :data:`MIN_DEPTH_OF_MEDIAN` of the median depth."""
    Xc = obs.points_world @ T[:3, :3].T + T[:3, 3]
    front = Xc[:, 2] > MIN_DEPTH_M
    if front.any():
        front &= Xc[:, 2] > MIN_DEPTH_OF_MEDIAN * float(np.median(Xc[front, 2]))
    Xc = np.where(front[:, None], Xc, [0.0, 0.0, 1.0])
    x, y, z = Xc[:, 0], Xc[:, 1], Xc[:, 2]
    inv_z = 1.0 / z
    u = cam.fx * x * inv_z + cam.cx
    v = cam.fy * y * inv_z + cam.cy
    ur = u - cam.bf * inv_z
    e = np.zeros((Xc.shape[0], 3))
    e[:, 0] = obs.uv[:, 0] - u
    e[:, 1] = obs.uv[:, 1] - v
    e[:, 2] = np.where(stereo, obs.u_right - ur, 0.0)
    # d(proj)/dXc, rows u, v, ur
    inv_z2 = inv_z * inv_z
    dP = np.zeros((Xc.shape[0], 3, 3))
    dP[:, 0, 0] = cam.fx * inv_z
    dP[:, 0, 2] = -cam.fx * x * inv_z2
    dP[:, 1, 1] = cam.fy * inv_z
    dP[:, 1, 2] = -cam.fy * y * inv_z2
    dP[:, 2, 0] = cam.fx * inv_z
    dP[:, 2, 2] = -(cam.fx * x - cam.bf) * inv_z2
    dP[:, 2, :] *= stereo[:, None]
    # dXc/dxi = [I, -[Xc]x] for a left perturbation
    J = np.empty((Xc.shape[0], 3, 6))
    J[:, :, :3] = -dP
    # -dP @ (-[X]x) = dP @ [X]x ; [X]x columns: c0=(0,z,-y), c1=(-z,0,x), c2=(y,-x,0)
    J[:, :, 3] = dP[:, :, 1] * z[:, None] - dP[:, :, 2] * y[:, None]
    J[:, :, 4] = -dP[:, :, 0] * z[:, None] + dP[:, :, 2] * x[:, None]
    J[:, :, 5] = dP[:, :, 0] * y[:, None] - dP[:, :, 1] * x[:, None]
    e[~front] = 0.0
    J[~front] = 0.0
    return e, J, front


def normal_equations_reference(T: F64, obs: PoseObservations, stereo: NDArray[np.bool_],
                               delta2: F64 | None, cam: RectifiedCamera
                               ) -> tuple[F64, F64, int]:
    """``H = J^T W J``, ``g = J^T W e`` by the chain rule (Huber weights when ``delta2`` is
    given) and the number of points in front of the camera."""
    e, J, front = residuals_and_jacobian(T, obs, stereo, cam)
    w = obs.inv_sigma2
    if delta2 is not None:
        c2 = (e * e).sum(axis=1) * w
        w = np.where(c2 > delta2, w * np.sqrt(delta2 / np.maximum(c2, 1e-12)), w)
    Jf = J.reshape(-1, 6)
    Jw = Jf * np.repeat(w, 3)[:, None]
    return Jw.T @ Jf, Jw.T @ e.reshape(-1), int(front.sum())


def _subset(obs: PoseObservations, idx: NDArray[np.intp]) -> PoseObservations:
    return PoseObservations(obs.points_world[idx], obs.uv[idx], obs.u_right[idx],
                            obs.inv_sigma2[idx])


def optimize_pose_reference(
    T_cam_world: F64,
    obs: PoseObservations,
    cam: RectifiedCamera,
    *,
    rounds: int = ROUNDS,
    iterations: int = ITERATIONS,
) -> PoseResult:
    """Refine a camera pose from 2D-3D matches and label every match inlier or outlier.

    ``T_cam_world`` is the initial guess (4x4). Each round optimises over the matches that
    passed the previous test (all of them in the first round), then re-tests every match.
    Matches behind the camera at the final pose are outliers. With fewer than
    :data:`MIN_EDGES` matches the pose is returned unchanged and the matches are labelled by
    the chi-square test at that pose.
    """
    n = len(obs)
    stereo = np.isfinite(obs.u_right)
    th = np.where(stereo, CHI2_STEREO, CHI2_MONO)
    T = orthonormalize(np.asarray(T_cam_world, dtype=np.float64))
    if n < MIN_EDGES:
        chi2, front = edge_chi2(T, obs, cam)
        inlier = (chi2 <= th) & front
        return PoseResult(T, inlier, chi2, int(inlier.sum()))
    inlier = np.ones(n, dtype=bool)
    chi2 = np.zeros(n)
    for rnd in range(rounds):
        robust = rnd < rounds - 1
        idx = np.flatnonzero(inlier)
        sub = _subset(obs, idx)
        st = stereo[idx]
        delta2 = th[idx]  # Huber delta^2 == threshold
        for _ in range(iterations):
            H, g, n_front = normal_equations_reference(T, sub, st, delta2 if robust else None,
                                                       cam)
            if n_front < MIN_EDGES:
                break
            H[np.diag_indices(6)] *= 1.0 + 1e-6
            H[np.diag_indices(6)] += 1e-9
            try:
                dx = np.asarray(-np.linalg.solve(H, g), dtype=np.float64)
            except np.linalg.LinAlgError:
                break
            T = se3_exp(dx) @ T
            if float(dx @ dx) < 1e-10:
                break
        chi2, front = edge_chi2(T, obs, cam)
        inlier = (chi2 <= th) & front
        if int(inlier.sum()) < MIN_EDGES:
            break
    return PoseResult(orthonormalize(T), inlier, chi2, int(inlier.sum()))
