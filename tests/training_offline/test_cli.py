"""edge-train's bad inputs end in one clear line (exit 2), before any work is done."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from training_offline.cli import main

REC = Path(__file__).resolve().parents[2] / "recordings" / "easy_car"


def _one_error_line(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    lines = [ln for ln in err.splitlines() if ln.startswith("edge-train: error:")]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("out, needle", [("model.txt", "NAME.onnx"),
                                         ("model.int8.onnx", "fp32 model")])
def test_bad_out_name(tmp_path: Path, capsys: pytest.CaptureFixture[str], out: str,
                      needle: str) -> None:
    assert main([str(REC), "--out", str(tmp_path / out)]) == 2
    _one_error_line(capsys, needle)


def test_out_is_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / "m.onnx"
    d.mkdir()
    assert main([str(REC), "--out", str(d)]) == 2
    _one_error_line(capsys, "folder")


def test_out_not_writable(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    assert main([str(REC), "--out", str(f / "m.onnx")]) == 2
    _one_error_line(capsys, "cannot write")


def test_missing_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(tmp_path / "nope"), "--out", str(tmp_path / "m.onnx")]) == 2
    _one_error_line(capsys, "nope", "no such folder")


def _short_copy(src: Path, dst: Path, frames: int) -> Path:
    """A copy of a native recording cut to its first ``frames`` frames."""
    shutil.copytree(src, dst)
    rows = (dst / "frames.csv").read_text().splitlines()
    (dst / "frames.csv").write_text("\n".join(rows[: frames + 1]) + "\n")
    for extra in ("masks.bin", "masks.csv", "groundtruth.txt"):
        (dst / extra).unlink(missing_ok=True)
    return dst


def test_too_few_frames(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = _short_copy(REC, tmp_path / "short", 12)
    assert main([str(rec), "--out", str(tmp_path / "m.onnx"), "--work",
                 str(tmp_path / "w")]) == 2
    _one_error_line(capsys, "12 frames", "at least")


def test_slam_never_initialises(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A recording of blank frames: nothing to track."""
    from edge.record.writer import RecordingWriter
    from edge.sources.replay import open_replay
    from edge.types import StereoFrame

    with open_replay(REC) as src:
        calib = src.calibration
        h, w = src[0].left.shape
    blank = np.full((h, w), 128, np.uint8)
    rec = tmp_path / "blank"
    with RecordingWriter(rec, calib, encoding="png") as wr:
        for i in range(40):
            wr.write(StereoFrame(index=i, t_ns=i * 50_000_000, left=blank, right=blank))
    assert main([str(rec), "--out", str(tmp_path / "m.onnx"), "--runs", "1", "--work",
                 str(tmp_path / "w")]) == 2
    _one_error_line(capsys, "never initialised")


def test_a_busy_work_folder_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    from training_offline.workdir import WorkLock

    work = tmp_path / "w"
    work.mkdir()
    with WorkLock(work):
        assert main([str(REC), "--out", str(tmp_path / "m.onnx"), "--work", str(work)]) == 2
    _one_error_line(capsys, "another edge-train is using this work folder")


@pytest.mark.parametrize("levels, needle", [("0", "at least 1"), ("4", "multiple of 128")])
def test_bad_pyramid_levels(tmp_path: Path, capsys: pytest.CaptureFixture[str], levels: str,
                            needle: str) -> None:
    assert main([str(REC), "--out", str(tmp_path / "m.onnx"), "--pyramid-levels", levels,
                 "--work", str(tmp_path / "w")]) == 2
    _one_error_line(capsys, "--pyramid-levels", needle)


@pytest.mark.parametrize("option", ["--distractors", "--enlarge"])
@pytest.mark.parametrize("share", ["-0.1", "1.5"])
def test_bad_augmentation_share(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                option: str, share: str) -> None:
    assert main([str(REC), "--out", str(tmp_path / "m.onnx"), option, share,
                 "--work", str(tmp_path / "w")]) == 2
    _one_error_line(capsys, option, "from 0 to 1")


def test_a_negative_seed_is_one_clear_error(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(REC), "--out", str(tmp_path / "m.onnx"), "--seed", "-1",
                 "--work", str(tmp_path / "w")]) == 2
    _one_error_line(capsys, "--seed", ">= 0")


@pytest.mark.parametrize("weight", ["0", "-2"])
def test_a_final_dynamic_weight_that_is_not_positive_is_one_clear_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], weight: str) -> None:
    assert main([str(REC), "--out", str(tmp_path / "m.onnx"), "--final-dynamic-weight", weight,
                 "--work", str(tmp_path / "w")]) == 2
    _one_error_line(capsys, "--final-dynamic-weight", "> 0")
