"""Local bundle adjustment: keyframe poses and map points refined together.

:func:`solve_schur` is the solver the runtime uses: Levenberg-Marquardt on the Schur complement
(points eliminated), fully vectorised numpy. It follows ORB-SLAM2's local BA: a robust (Huber)
pass, then the observations failing the chi-square test (or behind the camera) are dropped and
a second pass runs without them. :mod:`edge.slam.ba_reference` solves the same
:class:`BAProblem` with gtsam and with scipy, for comparison and tests.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from edge.slam.geometry import se3_exp
from edge.slam.optimizer import CHI2_MONO, CHI2_STEREO
from edge.types import RectifiedCamera

log = logging.getLogger(__name__)

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


@dataclass(frozen=True)
class BAProblem:
    """``k`` poses, ``p`` points, ``o`` observations.

    poses ``(k, 4, 4)`` T_cam_world; fixed ``(k,)`` bool (held constant); xyz ``(p, 3)``;
    obs_pose / obs_point ``(o,)`` indices; uv ``(o, 2)``; u_right ``(o,)`` (NaN = mono);
    inv_sigma2 ``(o,)``.
    """

    poses: F64
    fixed: NDArray[np.bool_]
    xyz: F64
    obs_pose: I64
    obs_point: I64
    uv: F64
    u_right: F64
    inv_sigma2: F64


@dataclass(frozen=True)
class BAResult:
    """Refined ``poses`` and ``xyz``; ``inlier`` ``(o,)`` the observations kept; final ``cost``
    (sum of chi2 of the inliers); ``interrupted``: stopped early on request (the values are
    the best reached until then)."""

    poses: F64
    xyz: F64
    inlier: NDArray[np.bool_]
    cost: float
    interrupted: bool = False


def observation_chi2(problem: BAProblem, poses: F64, xyz: F64, cam: RectifiedCamera) -> F64:
    """Weighted squared reprojection error of every observation; ``inf`` behind the camera."""
    R = poses[problem.obs_pose, :3, :3]
    t = poses[problem.obs_pose, :3, 3]
    Xc = np.einsum("nij,nj->ni", R, xyz[problem.obs_point]) + t
    z = Xc[:, 2]
    zs = np.where(z > 1e-6, z, 1e-6)
    u = cam.fx * Xc[:, 0] / zs + cam.cx
    v = cam.fy * Xc[:, 1] / zs + cam.cy
    e2 = (problem.uv[:, 0] - u) ** 2 + (problem.uv[:, 1] - v) ** 2
    st = np.isfinite(problem.u_right)
    e2 = e2 + np.where(st, (problem.u_right - (u - cam.bf / zs)) ** 2, 0.0)
    chi2 = e2 * problem.inv_sigma2
    return np.where(z > 1e-6, chi2, np.inf)


def thresholds(problem: BAProblem) -> F64:
    """Chi-square threshold of every observation: 7.815 stereo, 5.991 mono."""
    return np.where(np.isfinite(problem.u_right), CHI2_STEREO, CHI2_MONO)


def _huber_cost(chi2: F64, delta2: F64) -> F64:
    return np.where(chi2 <= delta2, chi2, 2.0 * np.sqrt(delta2 * chi2) - delta2)


def _segment_sum(values: F64, order: I64, starts: I64, keys: I64, n: int) -> F64:
    """Sum ``values`` (first axis) per key: ``order`` sorts by key, ``starts`` are the segment
    starts in sorted order and ``keys`` the key of each segment; result ``(n, ...)``."""
    out = np.zeros((n, *values.shape[1:]))
    if order.shape[0]:
        out[keys] = np.add.reduceat(values[order], starts, axis=0)
    return out


def _segments(key: I64) -> tuple[I64, I64, I64]:
    order = np.argsort(key, kind="stable")
    k = key[order]
    if k.shape[0] == 0:
        e = np.zeros(0, np.int64)
        return e, e, e
    first = np.ones(k.shape[0], bool)
    first[1:] = k[1:] != k[:-1]
    starts = np.flatnonzero(first)
    return order, starts, k[starts]


class _SchurSystem:
    """Residuals, Jacobian blocks and the Schur-reduced normal equations of a BAProblem.

    Sort orders for the block sums are computed once; every iteration is a fixed sequence of
    batched matrix products and segment sums (no Python loop over points or observations).
    """

    def __init__(self, problem: BAProblem, cam: RectifiedCamera) -> None:
        self.p = problem
        self.cam = cam
        self.free = np.flatnonzero(~problem.fixed)
        self.kf = int(self.free.shape[0])
        self.npt = int(problem.xyz.shape[0])
        slot_of_pose = np.full(problem.poses.shape[0], -1, np.int64)
        slot_of_pose[self.free] = np.arange(self.kf)
        self.stereo = np.isfinite(problem.u_right)
        self.slot = slot_of_pose[problem.obs_pose]
        self.has = np.flatnonzero(self.slot >= 0)
        self.seg_pt = _segments(problem.obs_point)
        self.seg_slot = _segments(self.slot[self.has])
        self.seg_pt_h = _segments(problem.obs_point[self.has])
        # pairs of free-pose observations of the same point -> blocks of W V^-1 W^T
        pts_h = problem.obs_point[self.has]
        order = np.argsort(pts_h, kind="stable")
        ps = pts_h[order]
        counts = np.bincount(ps, minlength=self.npt) if ps.shape[0] else np.zeros(self.npt, int)
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        rep = counts[ps]
        a = np.repeat(np.arange(ps.shape[0]), rep)
        base = np.repeat(start[ps], rep)
        within = np.arange(a.shape[0]) - np.repeat(np.cumsum(rep) - rep, rep)
        b = base + within
        self.pair_a = order[a]  # indices into has
        self.pair_b = order[b]
        sa = self.slot[self.has][self.pair_a]
        sb = self.slot[self.has][self.pair_b]
        self.seg_pair = _segments(sa * max(self.kf, 1) + sb)

    def evaluate(self, poses: F64, xyz: F64) -> tuple[F64, F64, F64, F64]:
        """Residuals ``(o, 3)``, pose Jacobians ``(o, 3, 6)``, point Jacobians ``(o, 3, 3)``,
        chi2 ``(o,)``."""
        p, c = self.p, self.cam
        R = poses[p.obs_pose, :3, :3]
        Xc = np.matmul(R, xyz[p.obs_point][:, :, None])[:, :, 0] + poses[p.obs_pose, :3, 3]
        x, y = Xc[:, 0], Xc[:, 1]
        z = np.maximum(Xc[:, 2], 1e-6)
        u = c.fx * x / z + c.cx
        v = c.fy * y / z + c.cy
        e = np.empty((x.shape[0], 3))
        e[:, 0] = p.uv[:, 0] - u
        e[:, 1] = p.uv[:, 1] - v
        e[:, 2] = np.where(self.stereo, p.u_right - (u - c.bf / z), 0.0)
        dP = np.zeros((x.shape[0], 3, 3))
        dP[:, 0, 0] = c.fx / z
        dP[:, 0, 2] = -c.fx * x / z**2
        dP[:, 1, 1] = c.fy / z
        dP[:, 1, 2] = -c.fy * y / z**2
        dP[:, 2, 0] = c.fx / z
        dP[:, 2, 2] = -(c.fx * x - c.bf) / z**2
        dP[:, 2, :] *= self.stereo[:, None]
        Jp = np.empty((x.shape[0], 3, 6))
        Jp[:, :, :3] = -dP
        Jp[:, :, 3] = dP[:, :, 1] * z[:, None] - dP[:, :, 2] * y[:, None]
        Jp[:, :, 4] = -dP[:, :, 0] * z[:, None] + dP[:, :, 2] * x[:, None]
        Jp[:, :, 5] = dP[:, :, 0] * y[:, None] - dP[:, :, 1] * x[:, None]
        Jx = -np.matmul(dP, R)
        chi2 = (e * e).sum(axis=1) * p.inv_sigma2
        chi2 = np.where(Xc[:, 2] > 1e-6, chi2, np.inf)
        return e, Jp, Jx, chi2

    def step(self, e: F64, Jp: F64, Jx: F64, w: F64, lam: float) -> tuple[F64, F64]:
        """LM step ``(k_free, 6)`` for poses and ``(p, 3)`` for points, weights ``w (o,)``."""
        kf, npt = self.kf, self.npt
        wJxT = (Jx * w[:, None, None]).transpose(0, 2, 1)  # (o, 3, 3)
        V = _segment_sum(np.matmul(wJxT, Jx), *self.seg_pt, npt)
        bp = _segment_sum(-np.matmul(wJxT, e[:, :, None])[:, :, 0], *self.seg_pt, npt)
        idx3 = np.arange(3)
        V[:, idx3, idx3] = V[:, idx3, idx3] * (1.0 + lam) + 1e-9
        Vinv = np.linalg.inv(V)
        if kf == 0:
            return np.zeros((0, 6)), np.matmul(Vinv, bp[:, :, None])[:, :, 0]
        h = self.has
        wJpT = (Jp[h] * w[h, None, None]).transpose(0, 2, 1)  # (h, 6, 3)
        U = _segment_sum(np.matmul(wJpT, Jp[h]), *self.seg_slot, kf)
        bc = _segment_sum(-np.matmul(wJpT, e[h][:, :, None])[:, :, 0], *self.seg_slot, kf)
        idx6 = np.arange(6)
        U[:, idx6, idx6] = U[:, idx6, idx6] * (1.0 + lam) + 1e-9
        W = np.matmul(wJpT, Jx[h])  # (h, 6, 3)
        pts_h = self.p.obs_point[h]
        Y = np.matmul(W, Vinv[pts_h])  # W V^-1, (h, 6, 3)
        blocks = np.matmul(Y[self.pair_a], W[self.pair_b].transpose(0, 2, 1))  # (pairs, 6, 6)
        Sb = _segment_sum(blocks, *self.seg_pair, kf * kf).reshape(kf, kf, 6, 6)
        Sb[np.arange(kf), np.arange(kf)] -= U
        S = -Sb.transpose(0, 2, 1, 3).reshape(6 * kf, 6 * kf)
        yb = np.matmul(Y, bp[pts_h][:, :, None])[:, :, 0]
        rhs = bc - _segment_sum(yb, *self.seg_slot, kf)
        dc = np.linalg.solve(S, rhs.reshape(-1)).reshape(kf, 6)
        wtd = _segment_sum(
            np.matmul(W.transpose(0, 2, 1), dc[self.slot[h]][:, :, None])[:, :, 0],
            *self.seg_pt_h, npt,
        )
        dp = np.matmul(Vinv, (bp - wtd)[:, :, None])[:, :, 0]
        return np.asarray(dc, np.float64), np.asarray(dp, np.float64)


def solve_schur(
    problem: BAProblem, cam: RectifiedCamera, iterations: tuple[int, int] = (5, 10), *,
    should_stop: Callable[[], bool] | None = None,
) -> BAResult:
    """Local BA by Levenberg-Marquardt on the Schur complement (points eliminated), in numpy.

    The first pass uses a Huber kernel (``delta^2`` = the chi-square threshold of each edge);
    edges failing the chi-square test are then dropped and the second pass is plain least
    squares. Poses are updated by left perturbation, points additively.

    ``should_stop`` is asked before every iteration (ORB-SLAM2 stops its local BA when a new
    keyframe arrives): once it answers True no further step is taken, the second pass is
    skipped, and the result holds the values reached so far (every accepted step lowered the
    cost), with the observations labelled by the chi-square test there.
    """
    sysm = _SchurSystem(problem, cam)
    th = thresholds(problem)
    poses = problem.poses.copy()
    xyz = problem.xyz.copy()
    active = np.ones(problem.obs_pose.shape[0], bool)
    stopped = False
    for rnd, iters in enumerate(iterations):
        if stopped:
            break
        robust = rnd == 0
        lam = 1e-3
        e, Jp, Jx, chi2 = sysm.evaluate(poses, xyz)

        def total(c: F64, act: NDArray[np.bool_] = active, rb: bool = robust) -> float:
            c = np.where(act, c, 0.0)
            return float((_huber_cost(c, th) if rb else c).sum())

        cost = total(chi2)
        for _ in range(iters):
            if should_stop is not None and should_stop():
                stopped = True
                break
            w = problem.inv_sigma2 * active
            if robust:
                big = chi2 > th
                w = np.where(big, w * np.sqrt(th / np.maximum(chi2, 1e-12)), w)
            w = np.where(np.isfinite(chi2), w, 0.0)
            dc, dp = sysm.step(e, Jp, Jx, w, lam)
            new_poses = poses.copy()
            for j, i in enumerate(sysm.free.tolist()):
                new_poses[i] = se3_exp(dc[j]) @ poses[i]
            new_xyz = xyz + dp
            e2, Jp2, Jx2, chi2_new = sysm.evaluate(new_poses, new_xyz)
            new_cost = total(chi2_new)
            if new_cost < cost:
                poses, xyz, e, Jp, Jx, chi2 = new_poses, new_xyz, e2, Jp2, Jx2, chi2_new
                converged = cost - new_cost < 1e-6 * cost
                cost = new_cost
                lam = max(lam / 10.0, 1e-9)
                if converged:
                    break
            else:
                lam *= 10.0
                if lam > 1e6:
                    break
        active = chi2 <= th
    _, _, _, chi2 = sysm.evaluate(poses, xyz)
    inl = chi2 <= th
    return BAResult(poses, xyz, inl, float(chi2[inl].sum()), interrupted=stopped)
