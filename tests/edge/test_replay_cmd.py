"""``open_replay`` picks the reader from the folder; ``edge-slam --replay`` runs and reports."""

from __future__ import annotations

from pathlib import Path

import pytest

from edge.cli import main
from edge.errors import RecordingError
from edge.record.writer import RecordingWriter
from edge.sources.euroc import EurocReader, write_euroc
from edge.sources.recording import RecordingReader
from edge.sources.replay import open_replay
from tests.edge.stereo_fixtures import distorted_calibration, frames, rectified_calibration


@pytest.fixture
def native(tmp_path: Path) -> Path:
    cal = distorted_calibration(96, 64)
    with RecordingWriter(tmp_path / "native", cal, encoding="png") as w:
        for f in frames(cal, 5):
            w.write(f)
    return tmp_path / "native"


def test_open_replay_picks_the_reader(native: Path, tmp_path: Path) -> None:
    with open_replay(native) as r:
        assert isinstance(r, RecordingReader) and len(r) == 5
        write_euroc(tmp_path / "euroc", r, r.calibration)
    for path in (tmp_path / "euroc", tmp_path / "euroc" / "mav0"):
        with open_replay(path) as e:
            assert isinstance(e, EurocReader) and len(e) == 5


def test_open_replay_explains_what_it_expected(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="no such folder"):
        open_replay(tmp_path / "missing")
    with pytest.raises(RecordingError, match="neither a native recording"):
        open_replay(tmp_path)
    (tmp_path / "file").write_text("x")
    with pytest.raises(RecordingError, match="not a folder"):
        open_replay(tmp_path / "file")


def test_replay_command_reads_rectifies_and_reports_stages(
        native: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--replay", str(native), "--no-publish", "--mask", "none"]) == 0
    out = capsys.readouterr().out
    assert f"replayed 5 frames from {native} (native, 96x64, rectified here)" in out
    assert "read " in out and "rectify " in out and "ms/frame" in out


def test_max_frames_and_loop(native: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--replay", str(native), "--max-frames", "3", "--no-publish",
                 "--mask", "none"]) == 0
    assert "replayed 3 frames" in capsys.readouterr().out
    assert main(["--replay", str(native), "--loop", "--max-frames", "12", "--no-publish",
                 "--mask", "none"]) == 0
    assert "replayed 12 frames" in capsys.readouterr().out


def test_rectified_recording_is_passed_through(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    cal = rectified_calibration(64, 48)
    with RecordingWriter(tmp_path / "r", cal, encoding="gray8") as w:
        for f in frames(cal, 2, with_truth=False):
            w.write(f)
    assert main(["--replay", str(tmp_path / "r"), "--no-publish", "--mask", "none"]) == 0
    assert "already rectified" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--mask", "/nonexistent/masks"],
         "--mask: not model, none, gt, lk, a .onnx/.json model or an existing folder"),
        (["--max-frames", "0"], "--max-frames must be positive"),
    ],
)
def test_refusals_are_one_line(native: Path, capsys: pytest.CaptureFixture[str],
                               extra: list[str], message: str) -> None:
    assert main(["--replay", str(native), "--no-publish", "--mask", "none", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("edge-slam: error: ") and message in err[-1]
    assert not any("Traceback" in line for line in err)


def test_bad_recording_is_one_line(native: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (native / "frames.csv").write_text("t_ns,offset,size\n1,0,x\n")
    assert main(["--replay", str(native), "--no-publish", "--mask", "none"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"edge-slam: error: {native / 'frames.csv'}: row 2: expected three integers " \
                  "'t_ns,offset,size', got '1,0,x'"
