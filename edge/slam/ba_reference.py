"""Reference local-BA back ends, to compare with :func:`~edge.slam.bundle_adjustment.solve_schur`.

* :func:`solve_gtsam` — a gtsam factor graph (``GenericStereoFactor3D`` /
  ``GenericProjectionFactorCal3_S2`` with a Huber m-estimator), Levenberg-Marquardt. Same
  optimum as the Schur solver; building the graph from Python makes it several times slower.
* :func:`solve_scipy` — ``scipy.optimize.least_squares`` ('trf', sparse analytic Jacobian,
  ``lsmr``, Huber loss on whitened residuals). On the clean windows the runtime produces it
  reaches the same cost; on robust problems with planted outliers and a budget of a few dozen
  evaluations it does not converge.

Neither runs in the runtime. gtsam is imported only when :func:`solve_gtsam` is called.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.optimize import least_squares

from edge.slam.bundle_adjustment import BAProblem, BAResult, observation_chi2, thresholds
from edge.slam.geometry import se3_exp
from edge.slam.optimizer import CHI2_MONO
from edge.transforms import invert_T
from edge.types import RectifiedCamera

F64 = NDArray[np.float64]


class _ScipyModel:
    def __init__(self, problem: BAProblem, active: NDArray[np.bool_], cam: RectifiedCamera):
        self.p = problem
        self.cam = cam
        self.active = np.flatnonzero(active)
        self.free = np.flatnonzero(~problem.fixed)
        self.pose_col = np.full(problem.poses.shape[0], -1, np.int64)
        self.pose_col[self.free] = np.arange(self.free.shape[0]) * 6
        self.n_pose = 6 * self.free.shape[0]
        self.n = self.n_pose + 3 * problem.xyz.shape[0]
        self.sw = np.sqrt(problem.inv_sigma2[self.active])
        self.st = np.isfinite(problem.u_right[self.active])

    def unpack(self, x: F64) -> tuple[F64, F64]:
        poses = self.p.poses.copy()
        for j, i in enumerate(self.free.tolist()):
            poses[i] = se3_exp(x[6 * j : 6 * j + 6]) @ self.p.poses[i]
        return poses, x[self.n_pose :].reshape(-1, 3)

    def _proj(self, x: F64) -> tuple[F64, F64, F64, F64]:
        poses, xyz = self.unpack(x)
        a = self.active
        R = poses[self.p.obs_pose[a], :3, :3]
        t = poses[self.p.obs_pose[a], :3, 3]
        Xc = np.einsum("nij,nj->ni", R, xyz[self.p.obs_point[a]]) + t
        z = np.maximum(Xc[:, 2], 1e-6)
        return Xc, z, R, poses

    def fun(self, x: F64) -> F64:
        Xc, z, _, _ = self._proj(x)
        a, c = self.active, self.cam
        u = c.fx * Xc[:, 0] / z + c.cx
        v = c.fy * Xc[:, 1] / z + c.cy
        r = np.empty((a.shape[0], 3))
        r[:, 0] = self.p.uv[a, 0] - u
        r[:, 1] = self.p.uv[a, 1] - v
        r[:, 2] = np.where(self.st, self.p.u_right[a] - (u - c.bf / z), 0.0)
        return (r * self.sw[:, None]).reshape(-1)

    def jac(self, x: F64) -> sp.csr_matrix:
        Xc, z, R, _ = self._proj(x)
        c, a = self.cam, self.active
        o = a.shape[0]
        xx, yy = Xc[:, 0], Xc[:, 1]
        dP = np.zeros((o, 3, 3))
        dP[:, 0, 0] = c.fx / z
        dP[:, 0, 2] = -c.fx * xx / z**2
        dP[:, 1, 1] = c.fy / z
        dP[:, 1, 2] = -c.fy * yy / z**2
        dP[:, 2, 0] = c.fx / z
        dP[:, 2, 2] = -(c.fx * xx - c.bf) / z**2
        dP[:, 2, :] *= self.st[:, None]
        dP *= self.sw[:, None, None]
        Jp = np.empty((o, 3, 6))
        Jp[:, :, :3] = -dP
        Jp[:, :, 3] = dP[:, :, 1] * z[:, None] - dP[:, :, 2] * yy[:, None]
        Jp[:, :, 4] = -dP[:, :, 0] * z[:, None] + dP[:, :, 2] * xx[:, None]
        Jp[:, :, 5] = dP[:, :, 0] * yy[:, None] - dP[:, :, 1] * xx[:, None]
        Jx = -np.einsum("nij,njk->nik", dP, R)
        rows = np.arange(3 * o).reshape(o, 3)
        pc = self.pose_col[self.p.obs_pose[a]]
        has = pc >= 0
        r_pose = np.repeat(rows[has], 6, axis=1).reshape(-1)
        c_pose = (pc[has][:, None, None] + np.arange(6)[None, None, :]).repeat(3, axis=1)
        v_pose = Jp[has].reshape(-1)
        r_pt = np.repeat(rows, 3, axis=1).reshape(-1)
        base = self.n_pose + 3 * self.p.obs_point[a]
        c_pt = (base[:, None, None] + np.arange(3)[None, None, :]).repeat(3, axis=1)
        data = np.concatenate([v_pose, Jx.reshape(-1)])
        ri = np.concatenate([r_pose, r_pt])
        ci = np.concatenate([c_pose.reshape(-1), c_pt.reshape(-1)])
        return sp.csr_matrix((data, (ri, ci)), shape=(3 * o, self.n))


def solve_scipy(
    problem: BAProblem, cam: RectifiedCamera, iterations: tuple[int, int] = (5, 10)
) -> BAResult:
    """Local BA with ``scipy.optimize.least_squares`` (robust pass, then inliers only)."""
    th = thresholds(problem)
    active = np.ones(problem.obs_pose.shape[0], bool)
    poses, xyz = problem.poses, problem.xyz
    for rnd, nfev in enumerate(iterations):
        base = BAProblem(poses, problem.fixed, xyz, problem.obs_pose, problem.obs_point,
                         problem.uv, problem.u_right, problem.inv_sigma2)
        model = _ScipyModel(base, active, cam)
        x0 = np.concatenate([np.zeros(model.n_pose), xyz.reshape(-1)])
        res = least_squares(
            model.fun, x0, jac=model.jac, method="trf", loss="huber" if rnd == 0 else "linear",
            f_scale=np.sqrt(CHI2_MONO), x_scale="jac", max_nfev=nfev, tr_solver="lsmr",
        )
        poses, xyz = model.unpack(res.x)
        chi2 = observation_chi2(problem, poses, xyz, cam)
        active = chi2 <= th
    chi2 = observation_chi2(problem, poses, xyz, cam)
    inl = chi2 <= th
    return BAResult(poses, xyz, inl, float(chi2[inl].sum()))


def solve_gtsam(
    problem: BAProblem, cam: RectifiedCamera, iterations: tuple[int, int] = (5, 10)
) -> BAResult:
    """Local BA with a gtsam factor graph (robust pass, then inliers only)."""
    import gtsam  # imported lazily: only this back end needs it

    th = thresholds(problem)
    K_st = gtsam.Cal3_S2Stereo(cam.fx, cam.fy, 0.0, cam.cx, cam.cy, cam.baseline_m)
    K_mono = gtsam.Cal3_S2(cam.fx, cam.fy, 0.0, cam.cx, cam.cy)
    X = gtsam.symbol_shorthand.X
    L = gtsam.symbol_shorthand.L
    poses, xyz = problem.poses, problem.xyz
    active = np.ones(problem.obs_pose.shape[0], bool)
    sigma = 1.0 / np.sqrt(problem.inv_sigma2)
    for rnd, iters in enumerate(iterations):
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        for i in range(poses.shape[0]):
            values.insert(X(i), gtsam.Pose3(invert_T(poses[i])))
            if problem.fixed[i]:
                graph.add(gtsam.NonlinearEqualityPose3(X(i), gtsam.Pose3(invert_T(poses[i]))))
        for j in range(xyz.shape[0]):
            values.insert(L(j), xyz[j])
        for o in np.flatnonzero(active).tolist():
            i, j = int(problem.obs_pose[o]), int(problem.obs_point[o])
            u, v = problem.uv[o]
            st = bool(np.isfinite(problem.u_right[o]))
            base = gtsam.noiseModel.Isotropic.Sigma(3 if st else 2, float(sigma[o]))
            noise = (
                gtsam.noiseModel.Robust.Create(
                    gtsam.noiseModel.mEstimator.Huber.Create(float(np.sqrt(th[o]))), base
                )
                if rnd == 0
                else base
            )
            if st:
                meas = gtsam.StereoPoint2(float(u), float(problem.u_right[o]), float(v))
                graph.add(gtsam.GenericStereoFactor3D(meas, noise, X(i), L(j), K_st))
            else:
                graph.add(gtsam.GenericProjectionFactorCal3_S2(
                    np.array([u, v]), noise, X(i), L(j), K_mono))
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(iters)
        out = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
        poses = np.array([invert_T(out.atPose3(X(i)).matrix()) for i in range(poses.shape[0])])
        xyz = np.array([out.atPoint3(L(j)) for j in range(xyz.shape[0])]).reshape(-1, 3)
        active = observation_chi2(problem, poses, xyz, cam) <= th
    chi2 = observation_chi2(problem, poses, xyz, cam)
    inl = chi2 <= th
    return BAResult(poses, xyz, inl, float(chi2[inl].sum()))
