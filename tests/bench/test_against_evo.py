"""Our ATE equals evo's (``evo_ape tum GT EST -a`` / ``-as``) to 1e-6 on the same random files.

evo is a test oracle only (GPL): it runs as the installed ``evo_ape`` command in a subprocess,
never imported. The trajectories are noisy, rotated, scaled, jittered and partly unmatched.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from edge.trajectory import Trajectory, write_tum
from edge.transforms import make_T, so3_exp
from tests.bench.test_ate_cmd import bench_main

EVO_APE = Path(sys.executable).parent / "evo_ape"


def _random_pair(seed: int, est_longer: bool) -> tuple[Trajectory, Trajectory]:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(120, 200))
    t = 1_500_000_000_000_000_000 + np.cumsum(rng.integers(40_000_000, 60_000_000, n))
    p = np.cumsum(rng.normal(0.0, 0.05, (n, 3)), axis=0)
    T = np.stack([make_T(so3_exp(rng.normal(0.0, 0.5, 3)), pi) for pi in p])
    gt = Trajectory.from_matrices(t.astype(np.int64), T)
    G = make_T(so3_exp(rng.normal(0.0, 1.5, 3)), rng.normal(0.0, 3.0, 3))
    scale = float(rng.uniform(0.3, 3.0))
    keep = np.sort(rng.choice(n, int(0.8 * n), replace=False))
    Te = T[keep].copy()
    Te[:, :3, 3] = scale * Te[:, :3, 3] + rng.normal(0.0, 0.03, (keep.size, 3))
    t_est = t[keep] + rng.integers(-4_000_000, 4_000_000, keep.size)  # jitter < max_diff
    # some poses with no ground-truth partner: midway between two ground-truth stamps (>= 20 ms
    # from both), so no ground-truth pose is claimed twice (evo would pair it twice, we once)
    mid = keep[::7][keep[::7] < n - 1]
    t_est[np.searchsorted(keep, mid)] = (t[mid] + t[mid + 1]) // 2
    order = np.argsort(t_est)
    t_est, Te = t_est[order], Te[order]
    unique = np.concatenate([[True], np.diff(t_est) > 0])
    est = Trajectory.from_matrices(t_est[unique].astype(np.int64), G @ Te[unique])
    if est_longer:  # a sparse ground truth: evo then starts the association from it
        gt = Trajectory(gt.t_ns[::3], gt.positions[::3], gt.quats_xyzw[::3])
    return gt, est


def _evo_rmse(gt: Path, est: Path, flags: list[str], workdir: Path) -> float:
    assert EVO_APE.is_file(), f"{EVO_APE} missing: install the dev extra (evo)"
    out = workdir / f"evo_{'_'.join(f.strip('-') for f in flags)}.zip"
    env = dict(os.environ, HOME=str(workdir), MPLBACKEND="Agg")
    subprocess.run(
        [str(EVO_APE), "tum", str(gt), str(est), *flags, "--save_results", str(out),
         "--no_warnings"],
        check=True, capture_output=True, env=env, timeout=120,
    )  # fmt: skip
    with zipfile.ZipFile(out) as zf:
        return float(json.loads(zf.read("stats.json"))["rmse"])


@pytest.mark.parametrize(("seed", "est_longer"), [(1, False), (2, False), (3, True)])
def test_ate_equals_evo(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], seed: int, est_longer: bool
) -> None:
    gt, est = _random_pair(seed, est_longer)
    gt_path, est_path = tmp_path / "gt.txt", tmp_path / "est.txt"
    write_tum(gt_path, gt)
    write_tum(est_path, est)
    for align, flags in (("se3", ["-a"]), ("sim3", ["-as"])):
        assert bench_main(["ate", str(gt_path), str(est_path), "--align", align]) == 0
        cap = capsys.readouterr()
        ours = float(cap.out.splitlines()[0])
        matched = int(re.search(r"matched (\d+) poses", cap.err).group(1))  # type: ignore[union-attr]
        assert 10 < matched < min(len(gt), len(est))  # some poses left unmatched
        theirs = _evo_rmse(gt_path, est_path, flags, tmp_path)
        assert ours == pytest.approx(theirs, abs=1e-6), (align, ours, theirs)
        assert ours > 0.01  # a real error, not two zeros agreeing
