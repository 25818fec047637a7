"""``edge-slam --replay`` on a short rendered recording, as a user runs it."""

from __future__ import annotations

from pathlib import Path

import pytest

from edge.record.outlier_log import OutlierLogReader
from edge.run_cmd import main
from edge.sources.replay import open_replay
from edge.trajectory import read_tum
from tests.edge.slam.recording_fixture import render


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return render(tmp_path_factory.mktemp("rec") / "easy_dragon", frames=10)


def test_writes_trajectory_outlier_log_masks_and_a_summary(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    traj, log, masks = tmp_path / "t.txt", tmp_path / "o.log", tmp_path / "masks"
    rc = main(["--replay", str(recording), "--mask", "gt", "--trajectory", str(traj),
               "--outlier-log", str(log), "--save-masks", str(masks), "--no-publish"])
    assert rc == 0
    with open_replay(recording) as src:
        t_in = [f.t_ns for f in src]
    est = read_tum(traj)
    assert est.t_ns.tolist() == t_in  # every frame tracked, input timestamps exactly
    assert [f.t_ns for f in OutlierLogReader(log)] == t_in
    assert sorted(p.name for p in masks.iterdir()) == sorted(f"{t:019d}.png" for t in t_in)
    out = capsys.readouterr().out
    assert f"tracked    {len(t_in)} / {len(t_in)} frames (100.0 %)" in out
    assert "tracked = estimated, not checked" in out  # "tracked" is not "correct"
    for word in ("frames/s", "keyframes", "map points", "extract", "track", "read",
                 "ground truth: ATE"):
        assert word in out
    # the saved masks work as --mask DIR
    traj2 = tmp_path / "t2.txt"
    assert main(["--replay", str(recording), "--mask", str(masks), "--trajectory", str(traj2),
                 "--no-publish"]) == 0
    assert read_tum(traj2).t_ns.tolist() == t_in


def test_max_frames_and_loop_keep_timestamps_increasing(recording: Path, tmp_path: Path) -> None:
    traj = tmp_path / "t.txt"
    rc = main(["--replay", str(recording), "--loop", "--max-frames", "14", "--trajectory",
               str(traj), "--no-publish", "--mask", "none"])
    assert rc == 0
    est = read_tum(traj)  # read_tum rejects timestamps that do not increase
    assert 10 <= len(est) <= 14


def test_bad_mask_folder_is_one_line_and_exit_2(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["--replay", str(recording), "--mask", str(tmp_path / "nope"), "--no-publish"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0] and "--mask" in err[0]


def test_a_euroc_folder_replays_too(recording: Path, tmp_path: Path) -> None:
    from edge.record.euroc_writer import write_euroc

    with open_replay(recording) as src:
        frames = list(src)
        write_euroc(tmp_path / "euroc", frames, src.calibration)
    traj = tmp_path / "t.txt"
    assert main(["--replay", str(tmp_path / "euroc"), "--trajectory", str(traj),
                 "--no-publish", "--mask", "none"]) == 0
    assert read_tum(traj).t_ns.tolist() == [f.t_ns for f in frames]
