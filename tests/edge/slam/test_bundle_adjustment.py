"""Local bundle adjustment back ends on a problem with a known answer."""

from __future__ import annotations

import numpy as np
import pytest

from edge.slam.ba_reference import solve_gtsam
from edge.slam.bundle_adjustment import BAProblem, observation_chi2, solve_schur
from edge.slam.geometry import se3_exp, transform_points
from tests.edge.slam.synthetic import CAMERA as CAM


def _problem(noise: float, n_out: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    k, p = 5, 300
    poses = np.array([se3_exp(np.r_[-0.1 * i, 0.02 * i, 0.05 * i, 0.01 * i, 0.02 * i, 0.0])
                      for i in range(k)])
    X = rng.uniform([-3, -2, 3], [3, 2, 8], (p, 3))
    op, opt, uv, ur = [], [], [], []
    for i in range(k):
        Xc = transform_points(poses[i], X)
        u = CAM.fx * Xc[:, 0] / Xc[:, 2] + CAM.cx
        v = CAM.fy * Xc[:, 1] / Xc[:, 2] + CAM.cy
        r = u - CAM.bf / Xc[:, 2]
        vis = (u > 0) & (u < CAM.width) & (v > 0) & (v < CAM.height)
        idx = np.flatnonzero(vis)
        op += [i] * idx.size
        opt += idx.tolist()
        uv.append(np.c_[u, v][idx] + rng.normal(0, noise, (idx.size, 2)))
        rr = r[idx] + rng.normal(0, noise, idx.size)
        if i > 0:
            rr[idx % 2 == 1] = np.nan  # half the later observations are monocular
        ur.append(rr)
    uvs, urs = np.concatenate(uv), np.concatenate(ur)
    uvs[:n_out] += 25.0
    fixed = np.zeros(k, bool)
    fixed[0] = True
    start = np.array([np.eye(4) if f else se3_exp(rng.normal(0, 0.01, 6)) for f in fixed]) @ poses
    prob = BAProblem(start, fixed, X + rng.normal(0, 0.03, X.shape), np.array(op), np.array(opt),
                     uvs, urs, np.ones(len(op)))
    return prob, poses, X


@pytest.mark.parametrize("solver", [solve_schur, solve_gtsam])
def test_clean_problem_converges_to_the_truth(solver) -> None:
    prob, poses, X = _problem(noise=0.0, n_out=0)
    res = solver(prob, CAM, iterations=(10, 30))
    assert res.inlier.all()
    np.testing.assert_allclose(res.poses, poses, atol=1e-4)
    seen = np.bincount(prob.obs_point, minlength=X.shape[0]) >= 2  # the others are unobservable
    assert seen.sum() > 200
    np.testing.assert_allclose(res.xyz[seen], X[seen], atol=1e-3)


def test_schur_rejects_the_planted_outliers_and_matches_gtsam() -> None:
    prob, poses, _ = _problem(noise=0.5, n_out=40)
    ours = solve_schur(prob, CAM)
    ref = solve_gtsam(prob, CAM)
    assert not ours.inlier[:40].any()
    assert ours.inlier[40:].mean() > 0.9
    assert np.abs(ours.poses - poses).max() < 5e-3
    # same optimum as gtsam: costs within 1% over the same inlier set
    both = ours.inlier & ref.inlier
    c_ours = observation_chi2(prob, ours.poses, ours.xyz, CAM)[both].sum()
    c_ref = observation_chi2(prob, ref.poses, ref.xyz, CAM)[both].sum()
    assert abs(c_ours - c_ref) < 0.01 * c_ref


def test_fixed_poses_do_not_move() -> None:
    prob, _, _ = _problem(noise=0.3, n_out=0)
    res = solve_schur(prob, CAM)
    np.testing.assert_array_equal(res.poses[0], prob.poses[0])
