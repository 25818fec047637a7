"""edge.trajectory: exact ns timestamps, round trips, streaming, and one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from edge.errors import TrajectoryError
from edge.trajectory import Trajectory, TumWriter, read_tum, seconds_text_to_ns, write_tum
from edge.transforms import make_T, so3_exp


def _traj(n: int) -> Trajectory:
    t = 1_403_636_579_763_555_584 + np.arange(n, dtype=np.int64) * 50_000_001
    T = np.stack(
        [
            make_T(
                so3_exp(np.array([0.1 * i, 0.2, -0.1 * i])),
                np.array([i, 2.0 * i, -i], dtype=np.float64),
            )
            for i in range(n)
        ]
    )
    return Trajectory.from_matrices(t, T)


def test_seconds_text_is_converted_exactly() -> None:
    assert seconds_text_to_ns("1403636579.763555584") == 1_403_636_579_763_555_584
    assert seconds_text_to_ns("1.5") == 1_500_000_000
    assert seconds_text_to_ns("1e-9") == 1
    with pytest.raises(ValueError):
        seconds_text_to_ns("nan")


def test_write_then_read_round_trips_ns_and_poses(tmp_path: Path) -> None:
    traj = _traj(7)
    write_tum(tmp_path / "t.txt", traj)
    back = read_tum(tmp_path / "t.txt")
    np.testing.assert_array_equal(back.t_ns, traj.t_ns)
    np.testing.assert_allclose(back.positions, traj.positions, atol=1e-9)
    np.testing.assert_allclose(back.matrices(), traj.matrices(), atol=1e-8)
    assert not (tmp_path / "t.txt.tmp").exists()


def test_streaming_writer_flushes_every_pose(tmp_path: Path) -> None:
    traj = _traj(3)
    with TumWriter(tmp_path / "s.txt") as w:
        for t, M in zip(traj.t_ns, traj.matrices(), strict=True):
            w.write(int(t), M)
            assert len(read_tum(tmp_path / "s.txt")) == w.count  # readable mid-stream
    assert w.count == 3


def test_reader_accepts_commas_comments_and_unnormalised_quaternions(tmp_path: Path) -> None:
    p = tmp_path / "c.txt"
    p.write_text("# t x y z qx qy qz qw\n\n1.0,1,2,3,0,0,0,2\n2.0 1 2 3 0 0 0 1\n")
    traj = read_tum(p)
    assert len(traj) == 2
    np.testing.assert_allclose(traj.quats_xyzw[0], [0, 0, 0, 1.0])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "trajectory is empty"),
        ("1.0 0 0 0 0 0 1\n", "line 1: expected 8 values"),
        ("1.0 0 0 x 0 0 0 1\n", "line 1:"),
        ("1.0 0 0 inf 0 0 0 1\n", "line 1: non-finite value"),
        ("1.0 0 0 0 0 0 0 0\n", "line 1: zero quaternion"),
        ("1.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n", "line 2: timestamp 1.0 is not after"),
    ],
)
def test_bad_files_raise_one_line_naming_the_file(tmp_path: Path, text: str, message: str) -> None:
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(TrajectoryError) as info:
        read_tum(p)
    assert str(info.value).startswith(f"{p}: ")
    assert message in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(TrajectoryError, match="no such trajectory file"):
        read_tum(tmp_path / "missing.txt")


def test_out_of_range_timestamps_are_one_line_errors(tmp_path: Path) -> None:
    # found by the fuzz suite: these used to raise decimal.Overflow / OverflowError
    for t in ("1e309000000001", "9300000000.0", "-1e12"):
        path = tmp_path / "t.txt"
        path.write_text(f"{t} 0 0 0 0 0 0 1\n")
        with pytest.raises(TrajectoryError, match=r"line 1: timestamp .* is out of range"):
            read_tum(path)


def test_huge_values_are_refused_not_turned_into_nan(tmp_path: Path) -> None:
    # found by the fuzz suite: a quaternion of 1e308 overflowed its norm and became NaN
    path = tmp_path / "t.txt"
    path.write_text("1.0 0 0 0 1e308 1e308 0 1\n")
    with pytest.raises(TrajectoryError, match="line 1: value out of range"):
        read_tum(path)
