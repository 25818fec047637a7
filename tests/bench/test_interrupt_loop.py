"""Interruptions (issue 11): SIGINT / SIGTERM in the middle of a replay that records, writes a
trajectory, an outlier log and masks: every file is valid, nothing tracked is missing from the
recording, and replaying the interrupted recording gives the same poses. The 50-run random
loop is ``python -m bench.interrupt_loop`` (BENCHMARKS.md); this test interrupts mid-run for
sure (once poses are being written) and also checks that the checker catches damage."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench.interrupt_loop import RunCheck, check_outputs
from tests.edge.slam.recording_fixture import render

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return render(tmp_path_factory.mktemp("rec") / "easy_dragon", frames=8)


def _lines(path: Path) -> int:
    return len(path.read_text().splitlines()) if path.exists() else 0


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_mid_run_leaves_valid_files(recording: Path, tmp_path: Path,
                                           sig: signal.Signals) -> None:
    out = tmp_path / "out"
    out.mkdir()
    cmd = [sys.executable, "-m", "edge.cli", "--replay", str(recording), "--loop",
           "--record", str(out / "rec"), "--record-encoding", "png", "--trajectory",
           str(out / "t.txt"), "--outlier-log", str(out / "o.log"), "--save-masks",
           str(out / "masks"), "--no-publish", "--mask", "none"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 60
        while _lines(out / "t.txt") < 5 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()[1][-2000:]
            time.sleep(0.05)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err[-2000:]  # a first signal is a clean stop
    assert "Traceback" not in err
    check = RunCheck(0, sig.name, 0.0, proc.returncode)
    check_outputs(out, check, tolerance_m=0.005, shape=(360, 640))
    assert check.problems == []
    assert check.trajectory_poses >= 5
    assert check.outlier_frames >= check.trajectory_poses
    assert check.masks >= check.trajectory_poses
    assert check.recorded_frames is not None and check.recorded_frames >= check.trajectory_poses
    assert check.lost_frames == 0


def test_the_checker_finds_a_torn_trajectory_and_a_left_temporary(tmp_path: Path) -> None:
    (tmp_path / "t.txt").write_text("1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0\n")
    (tmp_path / "masks").mkdir()
    (tmp_path / "masks" / ".0000000000000000001.png.tmp").write_bytes(b"x")
    check = RunCheck(0, "SIGINT", 0.0, 0)
    check_outputs(tmp_path, check, tolerance_m=0.005, shape=(4, 4))
    assert any(p.startswith("trajectory:") for p in check.problems)
    assert any("temporary mask file left" in p for p in check.problems)
