"""``edge-bench ate``: the number on stdout, the count on stderr, one error line on bad input."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

from bench import ate_cmd, suite
from edge.cli_util import run_with_error_boundary
from edge.trajectory import Trajectory, write_tum
from edge.transforms import make_T, so3_exp

T0 = 1_600_000_000_000_000_000


def bench_main(argv: list[str]) -> int:
    """``edge-bench`` with the subcommands this package owns, wired as bench/cli.py wires them."""
    parser = argparse.ArgumentParser(prog="edge-bench")
    sub = parser.add_subparsers(dest="command", required=True)
    ate_cmd.register(sub)
    suite.register(sub)
    args = parser.parse_args(argv)
    return run_with_error_boundary(lambda: int(args.func(args)), "edge-bench")


def curve_trajectory(n: int, t0: int = T0, dt: int = 50_000_000) -> Trajectory:
    s = np.linspace(0.0, 2.0, n)
    p = np.stack([2 * np.cos(s), 0.2 * np.sin(4 * s), 1.5 * np.sin(s) + s], axis=1)
    T = np.stack(
        [make_T(so3_exp(np.array([0.0, si, 0.1 * si])), pi) for si, pi in zip(s, p, strict=True)]
    )
    return Trajectory.from_matrices(t0 + np.arange(n, dtype=np.int64) * dt, T)


@pytest.fixture
def gt_file(tmp_path: Path) -> Path:
    path = tmp_path / "gt.txt"
    write_tum(path, curve_trajectory(40))
    return path


def test_prints_the_rmse_then_the_count(
    tmp_path: Path, gt_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt = curve_trajectory(40)
    keep = np.arange(0, 40, 2)  # 20 poses, a constant 12.3456789 mm offset along y
    est = Trajectory(
        gt.t_ns[keep] + 3_000_000,
        gt.positions[keep] + np.array([0.0, 0.0123456789, 0.0]),
        gt.quats_xyzw[keep],
    )
    write_tum(tmp_path / "est.txt", est)
    rc = bench_main(["ate", str(gt_file), str(tmp_path / "est.txt"), "--align", "none"])
    out, err = capsys.readouterr()
    assert rc == 0
    lines = out.splitlines()
    assert len(lines) == 1
    assert float(lines[0]) == pytest.approx(0.0123456789, abs=1e-9)  # 9-decimal files
    assert len(lines[0].lstrip("0.").replace(".", "")) >= 7  # at least 7 significant digits
    assert "matched 20 poses" in err
    rc = bench_main(["ate", str(gt_file), str(tmp_path / "est.txt")])  # default: se3
    out, _ = capsys.readouterr()
    assert rc == 0 and float(out) < 1e-8


def test_sim3_recovers_scale(
    tmp_path: Path, gt_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt = curve_trajectory(40)
    T = gt.matrices()
    T[:, :3, 3] *= 0.25
    G = make_T(so3_exp(np.array([0.5, -0.2, 1.0])), np.array([1.0, 2.0, 3.0]))
    write_tum(tmp_path / "est.txt", Trajectory.from_matrices(gt.t_ns, G @ T))
    assert bench_main(["ate", str(gt_file), str(tmp_path / "est.txt"), "--align", "sim3"]) == 0
    out, err = capsys.readouterr()
    assert float(out) < 1e-7
    assert "scale 4" in err


def _bad(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "case",
    [
        ("est", None, "no such trajectory file"),
        ("est", "# only a comment\n\n", "trajectory is empty"),
        ("est", "1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 1\n", "line 2: expected 8 values"),
        ("est", "1.0 0 0 0 0 0 0 1\n2.0 0 0 zero 0 0 0 1\n", "line 2:"),
        ("est", "2.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n", "line 2: timestamp 1.0 is not after"),
        ("est", "5.0 0 0 0 0 0 0 1\n6.0 0 0 0 0 0 0 1\n7.0 1 0 0 0 0 0 1\n", "no pose is within"),
        ("gt", None, "no such trajectory file"),
    ],
)
def test_bad_input_is_one_line_naming_the_file(
    tmp_path: Path,
    gt_file: Path,
    capsys: pytest.CaptureFixture[str],
    case: tuple[str, str | None, str],
) -> None:
    which, content, message = case
    good_est = tmp_path / "good_est.txt"
    write_tum(good_est, curve_trajectory(40))
    bad = tmp_path / "bad.txt"
    if content is not None:
        bad.write_text(content)
    gt, est = (gt_file, bad) if which == "est" else (bad, good_est)
    rc = bench_main(["ate", str(gt), str(est)])
    out, err = capsys.readouterr()
    assert rc == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"edge-bench: error: {bad}: ")
    assert message in lines[0]
    assert "Traceback" not in err


def test_too_few_poses_and_static_sim3_blame_the_right_file(
    tmp_path: Path, gt_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt = curve_trajectory(40)
    two = _bad(tmp_path, "two.txt", "")
    write_tum(two, Trajectory(gt.t_ns[:2], gt.positions[:2], gt.quats_xyzw[:2]))
    assert bench_main(["ate", str(gt_file), str(two)]) == 2
    err = capsys.readouterr().err
    assert f"error: {two}: only 2 poses associated" in err
    static = tmp_path / "static_gt.txt"
    write_tum(static, Trajectory(gt.t_ns, np.zeros((40, 3)), gt.quats_xyzw))
    assert bench_main(["ate", str(static), str(gt_file), "--align", "sim3"]) == 2
    err = capsys.readouterr().err
    assert f"error: {static}: the ground truth does not move" in err
    # SE(3) on a static ground truth is defined: the spread of the estimate about its centroid
    assert bench_main(["ate", str(static), str(gt_file)]) == 0
    out, err = capsys.readouterr()
    spread = np.sqrt(np.mean(np.sum((gt.positions - gt.positions.mean(0)) ** 2, axis=1)))
    assert float(out) == pytest.approx(spread, abs=1e-8)
    assert "ground truth does not move" in err
