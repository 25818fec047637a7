"""Pose-only optimisation with a robust cost and exact per-match inlier/outlier labels.

The scheme follows ORB-SLAM2's motion-only bundle adjustment: 4 rounds of 10 Gauss-Newton
(Levenberg-damped) iterations; a Huber kernel with ``delta = sqrt(chi2 threshold)`` in rounds
1-3 and none in round 4; after every round *every* match (also those excluded before) is
re-tested against the chi-square threshold of its kind (5.991 for a monocular observation with
2 degrees of freedom, 7.815 for a stereo one with 3) and flagged inlier or outlier; the next
round optimises over the inliers only. The flags after the last round are the labels the
trainer learns from. A match whose point is not in front of the camera at the current estimate
is left out of that iteration's normal equations (its projection, and so its Jacobian, is
meaningless there) and is an outlier at the end of the round.

The rounds and iterations run compiled (:func:`_optimize_pose_kernel`, :mod:`edge.jit`: the
normal equations summed point by point, a 6x6 Cholesky solve). Without numba they run here in
numpy, vectorised: per iteration the ``(6, 3n)`` Jacobian written out column by column (no
``(n, 3, 3)`` chain rule) and ``H = J W J^T`` one matrix product. The two agree to rounding
(tested).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from edge import jit
from edge.slam.geometry import orthonormalize, se3_exp
from edge.types import RectifiedCamera

log = logging.getLogger(__name__)

F64 = NDArray[np.float64]

#: 95% chi-square quantile, 2 degrees of freedom (u, v).
CHI2_MONO: float = 5.991
#: 95% chi-square quantile, 3 degrees of freedom (u, v, u_right).
CHI2_STEREO: float = 7.815
#: Rounds of optimisation, iterations per round (ORB-SLAM2: 4 x 10).
ROUNDS: int = 4
ITERATIONS: int = 10
#: Fewer inlier edges than this stops the rounds early (the pose is then unreliable).
MIN_EDGES: int = 10


@dataclass(frozen=True)
class PoseObservations:
    """``n`` matches between map points and keypoints of one frame.

    Attributes:
        points_world: ``(n, 3)`` float64 map point positions.
        uv: ``(n, 2)`` float64 keypoint pixels in the (rectified) left image.
        u_right: ``(n,)`` float64 stereo ``x`` in the right image; NaN for a monocular
            observation.
        inv_sigma2: ``(n,)`` float64 information weight of the keypoint's pyramid level.
    """

    points_world: F64
    uv: F64
    u_right: F64
    inv_sigma2: F64

    def __len__(self) -> int:
        return int(self.points_world.shape[0])


@dataclass(frozen=True)
class PoseResult:
    """Outcome of :func:`optimize_pose`.

    ``inlier``: ``(n,)`` bool, the label of every match after the last round; ``chi2``: ``(n,)``
    its weighted squared error at the final pose; ``n_inliers`` the count of True.
    """

    T_cam_world: F64
    inlier: NDArray[np.bool_]
    chi2: F64
    n_inliers: int


#: Camera-frame depth (m) a point needs to count as in front of the camera.
MIN_DEPTH_M: float = 1e-6
#: Within an iteration a point also needs this fraction of the median depth of the matches:
#: just in front of the camera plane its Jacobian (~ f x / z^2) outweighs every other match
#: even under the Huber kernel. (Scale-free, so it holds for monocular maps too.)
MIN_DEPTH_OF_MEDIAN: float = 0.01

_DIAG = np.diag_indices(6)


def _depth_ok(z: F64) -> NDArray[np.bool_]:
    """``(n,)`` the camera-frame depths that count as in front for one iteration: above
    :data:`MIN_DEPTH_M` and above :data:`MIN_DEPTH_OF_MEDIAN` of the median of those."""
    zmin = float(z.min()) if z.size else 0.0
    if zmin > MIN_DEPTH_M and zmin > MIN_DEPTH_OF_MEDIAN * float(z.max()):
        return np.ones(z.shape[0], dtype=bool)  # all pass: the median is at most the maximum
    front = z > MIN_DEPTH_M
    if front.any():
        front &= z > MIN_DEPTH_OF_MEDIAN * float(np.median(z[front]))
    return front


@jit.kernel
def _normal_equations_kernel(T: Any, pw: Any, uv: Any, u_right: Any, stereo: Any, w_in: Any,
                             delta2: Any, robust: bool, use: Any, cam: Any, H: Any, g: Any,
                             z: Any) -> int:
    """:func:`_normal_equations` over the points ``use`` selects, in one pass: ``pw``
    ``(n, 3)``, ``uv`` ``(n, 2)``, ``cam`` ``fx, fy, cx, cy, bf``; fills ``H`` ``(6, 6)``, ``g``
    ``(6,)`` (``z`` ``(n,)`` is scratch) and returns how many points are in front
    (:func:`_depth_ok`'s rule)."""
    n = pw.shape[0]
    fx, fy, cx, cy, bf = cam[0], cam[1], cam[2], cam[3], cam[4]
    zmin = np.inf
    zmax = -np.inf
    n_used = 0
    for i in range(n):
        if use[i]:
            z[i] = T[2, 0] * pw[i, 0] + T[2, 1] * pw[i, 1] + T[2, 2] * pw[i, 2] + T[2, 3]
            zmin = min(zmin, z[i])
            zmax = max(zmax, z[i])
            n_used += 1
    z_cut = MIN_DEPTH_M  # a point counts when z > z_cut
    if n_used > 0 and not (zmin > MIN_DEPTH_M and zmin > MIN_DEPTH_OF_MEDIAN * zmax):
        ahead = np.empty(n_used)
        n_ahead = 0
        for i in range(n):
            if use[i] and z[i] > MIN_DEPTH_M:
                ahead[n_ahead] = z[i]
                n_ahead += 1
        if n_ahead > 0:
            z_cut = max(MIN_DEPTH_M, MIN_DEPTH_OF_MEDIAN * _median(ahead[:n_ahead]))
    acc = np.zeros(27)  # the 21 entries of H's upper triangle, then g
    j = np.empty(6)
    n_front = 0
    for i in range(n):
        if not use[i] or not z[i] > z_cut:
            continue
        n_front += 1
        px, py, pz = pw[i, 0], pw[i, 1], pw[i, 2]
        x = T[0, 0] * px + T[0, 1] * py + T[0, 2] * pz + T[0, 3]
        y = T[1, 0] * px + T[1, 1] * py + T[1, 2] * pz + T[1, 3]
        inv_z = 1.0 / z[i]
        xz = x * inv_z
        yz = y * inv_z
        u = fx * xz + cx
        e0 = uv[i, 0] - u
        e1 = uv[i, 1] - (fy * yz + cy)
        e2 = u_right[i] - (u - bf * inv_z) if stereo[i] else 0.0
        w = w_in[i]
        if robust:
            c2 = (e0 * e0 + e1 * e1 + e2 * e2) * w
            if c2 > delta2[i]:
                w = w * np.sqrt(delta2[i] / max(c2, 1e-12))
        a = fx * inv_z
        qu = fx * xz
        for row in range(3 if stereo[i] else 2):
            if row == 1:
                j[0] = 0.0
                j[1] = -fy * inv_z
                j[2] = fy * yz * inv_z
                j[3] = fy + fy * yz * yz
                j[4] = -fy * xz * yz
                j[5] = -fy * xz
                e = e1
            else:
                q = qu if row == 0 else qu - bf * inv_z
                j[0] = -a
                j[1] = 0.0
                j[2] = q * inv_z
                j[3] = q * yz
                j[4] = -fx - q * xz
                j[5] = fx * yz
                e = e0 if row == 0 else e2
            k = 0
            for r in range(6):
                wr = w * j[r]
                for c in range(r, 6):
                    acc[k] += wr * j[c]
                    k += 1
                acc[21 + r] += wr * e
    k = 0
    for r in range(6):
        for c in range(r, 6):
            H[r, c] = acc[k]
            H[c, r] = acc[k]
            k += 1
        g[r] = acc[21 + r]
    return n_front


@jit.kernel
def _solve_spd6(H: Any, b: Any, x: Any) -> bool:
    """``x = H^-1 b`` for a symmetric positive definite ``(6, 6)`` ``H`` (Cholesky); False if
    ``H`` is not positive definite."""
    L = np.zeros((6, 6))
    for r in range(6):
        for c in range(r + 1):
            acc = H[r, c]
            for k in range(c):
                acc -= L[r, k] * L[c, k]
            if r == c:
                if not acc > 0.0:
                    return False
                L[r, r] = np.sqrt(acc)
            else:
                L[r, c] = acc / L[c, c]
    y = np.empty(6)
    for r in range(6):
        acc = b[r]
        for k in range(r):
            acc -= L[r, k] * y[k]
        y[r] = acc / L[r, r]
    for r in range(5, -1, -1):
        acc = y[r]
        for k in range(r + 1, 6):
            acc -= L[k, r] * x[k]
        x[r] = acc / L[r, r]
    return True


@jit.kernel
def _left_multiply_exp(xi: Any, T: Any) -> None:
    """``T <- se3_exp(xi) @ T`` in place (:func:`edge.slam.geometry.se3_exp`'s formulas)."""
    wx, wy, wz = xi[3], xi[4], xi[5]
    theta = math.sqrt(wx * wx + wy * wy + wz * wz)
    if theta < 1e-12:
        ra, rb = 1.0, 0.0
    else:
        ra, rb = math.sin(theta) / theta, (1.0 - math.cos(theta)) / (theta * theta)
    if theta < 1e-10:
        va, vb = 0.5, 0.0
    else:
        va = (1.0 - math.cos(theta)) / theta**2
        vb = (theta - math.sin(theta)) / theta**3
    W = np.zeros((3, 3))
    W[0, 1] = -wz
    W[0, 2] = wy
    W[1, 0] = wz
    W[1, 2] = -wx
    W[2, 0] = -wy
    W[2, 1] = wx
    E = np.zeros((3, 4))  # the top rows of se3_exp(xi)
    for r in range(3):
        for c in range(3):
            w2 = W[r, 0] * W[0, c] + W[r, 1] * W[1, c] + W[r, 2] * W[2, c]
            eye = 1.0 if r == c else 0.0
            E[r, c] = eye + ra * W[r, c] + rb * w2
            E[r, 3] += (eye + va * W[r, c] + vb * w2) * xi[c]
    out = np.zeros((3, 4))
    for r in range(3):
        for c in range(4):
            acc = E[r, 3] if c == 3 else 0.0
            for k in range(3):
                acc += E[r, k] * T[k, c]
            out[r, c] = acc
    for r in range(3):
        for c in range(4):
            T[r, c] = out[r, c]


@jit.kernel
def _select(a: Any, k: int) -> float:
    """The ``k``-th smallest value of ``a`` (reordered in place; quickselect)."""
    lo, hi = 0, a.shape[0] - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                tmp = a[i]
                a[i] = a[j]
                a[j] = tmp
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return float(a[k])


@jit.kernel
def _median(a: Any) -> float:
    """The median of ``a`` (reordered in place) as ``np.median`` gives it: the middle value, or
    the mean of the two middle ones (numba's own ``np.median`` takes seconds to compile)."""
    n = a.shape[0]
    if n % 2:
        return _select(a, n // 2)
    return 0.5 * (_select(a, n // 2 - 1) + _select(a, n // 2))


@jit.kernel
def _chi2_labels(T: Any, pw: Any, uv: Any, u_right: Any, stereo: Any, isig: Any, th: Any,
                 cam: Any, chi2: Any, inlier: Any) -> int:
    """:func:`edge_chi2` and the chi-square test of every match; returns the inlier count."""
    fx, fy, cx, cy, bf = cam[0], cam[1], cam[2], cam[3], cam[4]
    count = 0
    for i in range(pw.shape[0]):
        px, py, pz = pw[i, 0], pw[i, 1], pw[i, 2]
        z = T[2, 0] * px + T[2, 1] * py + T[2, 2] * pz + T[2, 3]
        front = z > MIN_DEPTH_M
        inv_z = 1.0 / (z if front else MIN_DEPTH_M)
        u = fx * (T[0, 0] * px + T[0, 1] * py + T[0, 2] * pz + T[0, 3]) * inv_z + cx
        v = fy * (T[1, 0] * px + T[1, 1] * py + T[1, 2] * pz + T[1, 3]) * inv_z + cy
        du = uv[i, 0] - u
        dv = uv[i, 1] - v
        er = u_right[i] - (u - bf * inv_z) if stereo[i] else 0.0
        chi2[i] = (du * du + dv * dv + er * er) * isig[i]
        inlier[i] = front and chi2[i] <= th[i]
        if inlier[i]:
            count += 1
    return count


@jit.kernel
def _optimize_pose_kernel(T: Any, pw: Any, uv: Any, u_right: Any, stereo: Any, isig: Any,
                          th: Any, rounds: int, iterations: int, cam: Any, inlier: Any,
                          chi2: Any) -> None:
    """:func:`optimize_pose`'s rounds and iterations on ``T`` (in place); fills ``inlier`` and
    ``chi2``."""
    n = pw.shape[0]
    H = np.empty((6, 6))
    g = np.empty(6)
    dx = np.empty(6)
    z = np.empty(n)
    inlier[:] = True
    for rnd in range(rounds):
        robust = rnd < rounds - 1
        for _ in range(iterations):
            n_front = _normal_equations_kernel(T, pw, uv, u_right, stereo, isig, th, robust,
                                               inlier, cam, H, g, z)
            if n_front < MIN_EDGES:
                break
            for d in range(6):
                H[d, d] *= 1.0 + 1e-6
                H[d, d] += 1e-9
            if not _solve_spd6(H, -g, dx):
                break
            _left_multiply_exp(dx, T)
            if dx[0] ** 2 + dx[1] ** 2 + dx[2] ** 2 + dx[3] ** 2 + dx[4] ** 2 + dx[5] ** 2 < 1e-10:
                break
        if _chi2_labels(T, pw, uv, u_right, stereo, isig, th, cam, chi2, inlier) < MIN_EDGES:
            break


def warm_up() -> None:
    """Load (or, on a first run, compile) the optimiser's kernels now, before the first frame."""
    if jit.AVAILABLE:
        rng = np.random.default_rng(0)
        n = 2 * MIN_EDGES
        pw = np.c_[rng.uniform(-1, 1, (n, 2)), rng.uniform(3, 5, n)]
        uv = pw[:, :2] / pw[:, 2:] * 400.0 + (320.0, 240.0)
        ur = np.where(np.arange(n) % 2 == 0, uv[:, 0] - 40.0 / pw[:, 2], np.nan)
        cam = RectifiedCamera(640, 480, 400.0, 400.0, 320.0, 240.0, 0.1)
        optimize_pose(np.eye(4), PoseObservations(pw, uv, ur, np.ones(n)), cam)


def _camera_row(cam: RectifiedCamera) -> F64:
    return np.array([cam.fx, cam.fy, cam.cx, cam.cy, cam.bf])


def _normal_equations(
    T: F64, pw_t: F64, uv_t: F64, u_right: F64, stereo: NDArray[np.bool_], inv_sigma2: F64,
    delta2: F64 | None, cam: RectifiedCamera,
) -> tuple[F64, F64, int]:
    """Gauss-Newton normal equations ``H dx = -g`` of the weighted (robust when ``delta2``
    is given: Huber with ``delta^2 = delta2``) reprojection error at ``T``.

    ``pw_t`` ``(3, n)`` world points, ``uv_t`` ``(2, n)`` pixels, ``u_right`` ``(n,)`` (NaN for
    mono), ``stereo`` ``(n,)``, ``inv_sigma2`` ``(n,)``. Residuals ``e = obs - proj`` (third
    row 0 for mono); the Jacobian ``de/dxi`` of a left perturbation is written out row by row
    (ORB-SLAM2 / g2o's ``EdgeStereoSE3ProjectXYZOnlyPose``), points not in front
    (:func:`_depth_ok`) weigh nothing. Returns ``H`` ``(6, 6)``, ``g`` ``(6,)`` and how many
    points are in front.
    """
    R, t = T[:3, :3], T[:3, 3]
    xc = R @ pw_t + t[:, None]  # (3, n)
    x, y, z = xc[0], xc[1], xc[2]
    front = _depth_ok(z)
    n_front = int(front.sum())
    all_front = n_front == z.shape[0]
    if not all_front:  # as if at (0, 0, 1), weight 0
        x, y, z = np.where(front, x, 0.0), np.where(front, y, 0.0), np.where(front, z, 1.0)
    fx, fy, bf = cam.fx, cam.fy, cam.bf
    inv_z = 1.0 / z
    xz, yz = x * inv_z, y * inv_z
    u = fx * xz + cam.cx
    n = z.shape[0]
    e = np.empty((3, n))
    e[0] = uv_t[0] - u
    e[1] = uv_t[1] - (fy * yz + cam.cy)
    e[2] = np.where(stereo, u_right - (u - bf * inv_z), 0.0)
    w = inv_sigma2
    if not all_front:
        e[:, ~front] = 0.0
        w = np.where(front, w, 0.0)
    if delta2 is not None:
        c2 = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) * w
        w = np.where(c2 > delta2, w * np.sqrt(delta2 / np.maximum(c2, 1e-12)), w)
    # rows u, v, u_right of de/dxi, xi = (rho, phi); q = (proj_x - cx) z, per row
    a = fx * inv_z
    qu = fx * xz
    qr = qu - bf * inv_z
    J = np.zeros((6, 3, n))
    J[0, 0] = J[0, 2] = -a
    J[2, 0] = qu * inv_z
    J[3, 0] = qu * yz
    J[4, 0] = -fx - qu * xz
    J[5, 0] = J[5, 2] = fx * yz
    J[1, 1] = -fy * inv_z
    J[2, 1] = fy * yz * inv_z
    J[3, 1] = fy + fy * yz * yz
    J[4, 1] = -fy * xz * yz
    J[5, 1] = -fy * xz
    J[2, 2] = qr * inv_z
    J[3, 2] = qr * yz
    J[4, 2] = -fx - qr * xz
    Jf = J.reshape(6, 3 * n)
    w3 = np.empty((3, n))
    w3[0] = w3[1] = w
    w3[2] = np.where(stereo, w, 0.0)
    Jw = Jf * w3.reshape(1, 3 * n)
    return Jw @ Jf.T, Jw @ e.reshape(3 * n), n_front


def edge_chi2(
    T_cam_world: F64, obs: PoseObservations, cam: RectifiedCamera
) -> tuple[F64, NDArray[np.bool_]]:
    """Weighted squared error ``(n,)`` of every match at a pose, and whether it is in front."""
    Xc = obs.points_world @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    front = Xc[:, 2] > MIN_DEPTH_M
    inv_z = 1.0 / np.where(front, Xc[:, 2], MIN_DEPTH_M)
    u = cam.fx * Xc[:, 0] * inv_z + cam.cx
    v = cam.fy * Xc[:, 1] * inv_z + cam.cy
    e2 = (obs.uv[:, 0] - u) ** 2 + (obs.uv[:, 1] - v) ** 2
    stereo = np.isfinite(obs.u_right)
    er = np.where(stereo, obs.u_right - (u - cam.bf * inv_z), 0.0)
    return (e2 + er * er) * obs.inv_sigma2, front


def optimize_pose(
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
    if jit.AVAILABLE:
        inlier = np.ones(n, dtype=bool)
        chi2 = np.zeros(n)
        _optimize_pose_kernel(T, np.ascontiguousarray(obs.points_world, np.float64),
                              np.ascontiguousarray(obs.uv, np.float64),
                              np.asarray(obs.u_right, np.float64), stereo,
                              np.asarray(obs.inv_sigma2, np.float64), th, rounds, iterations,
                              _camera_row(cam), inlier, chi2)
        return PoseResult(orthonormalize(T), inlier, chi2, int(inlier.sum()))
    inlier = np.ones(n, dtype=bool)
    chi2 = np.zeros(n)
    for rnd in range(rounds):
        robust = rnd < rounds - 1
        idx = np.flatnonzero(inlier)
        pw_t = np.ascontiguousarray(obs.points_world[idx].T)
        uv_t = np.ascontiguousarray(obs.uv[idx].T)
        u_right, st, isig = obs.u_right[idx], stereo[idx], obs.inv_sigma2[idx]
        delta2 = th[idx] if robust else None  # Huber delta^2 == threshold
        for _ in range(iterations):
            H, g, n_front = _normal_equations(T, pw_t, uv_t, u_right, st, isig, delta2, cam)
            if n_front < MIN_EDGES:
                break
            H[_DIAG] *= 1.0 + 1e-6
            H[_DIAG] += 1e-9
            try:
                dx = np.asarray(-np.linalg.solve(H, g), dtype=np.float64)
            except np.linalg.LinAlgError:
                log.debug("pose optimisation: singular normal equations")
                break
            T = se3_exp(dx) @ T
            if float(dx @ dx) < 1e-10:
                break
        chi2, front = edge_chi2(T, obs, cam)
        inlier = (chi2 <= th) & front
        if int(inlier.sum()) < MIN_EDGES:
            break
    return PoseResult(orthonormalize(T), inlier, chi2, int(inlier.sum()))
