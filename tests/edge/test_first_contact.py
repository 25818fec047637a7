"""First contact: what a new user hits first, each case once a defect (issue 11), kept fixed.

Output paths are checked before the first frame and fail in one line; a torn index is said once
with its count; YAML syntax errors name the line; messages suggest only what exists.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import pytest

from edge.calib.io import load_calibration, save_calibration
from edge.errors import CalibrationError, InputError, RecordingError, TrajectoryError
from edge.record.writer import RecordingWriter
from edge.run_cmd import main
from edge.sources.euroc import load_sensor_yaml
from edge.sources.recording import RecordingReader
from edge.trajectory import TumWriter, read_tum
from tests.edge.slam.recording_fixture import render
from tests.edge.stereo_fixtures import frames, rectified_calibration

CAL = rectified_calibration()


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return render(tmp_path_factory.mktemp("rec") / "easy_dragon", frames=6)


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    errors = [ln for ln in lines if ln.startswith("edge-slam: error:")]
    assert len(errors) == 1, err
    return errors[0]


def _a_file(tmp: Path) -> Path:
    (tmp / "f").write_text("x")
    return tmp / "f"


@pytest.mark.parametrize(("option", "make", "words"), [
    ("--trajectory", lambda t: t, "--trajectory names a folder"),
    ("--trajectory", lambda t: _a_file(t) / "traj.txt", "is a file, not a folder"),
    ("--outlier-log", lambda t: t, "cannot write the outlier log"),
    ("--save-masks", _a_file, "--save-masks names a file"),
    ("--record", _a_file, "exists and is not a folder"),
])
def test_bad_output_path_fails_in_one_line_before_the_first_frame(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    *, option: str, make: object, words: str,
) -> None:
    target = make(tmp_path)  # type: ignore[operator]
    rc = main(["--replay", str(recording), "--no-publish", "--mask", "none", option,
               str(target)])
    assert rc == 2
    captured = capsys.readouterr()
    assert words in _one_error_line(captured.err)
    assert "replayed" not in captured.out  # no frame was processed


def test_tum_writer_unwritable_path_is_an_input_error(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="--trajectory"):
        TumWriter(tmp_path / "f" / "sub" / "t.txt")


def test_ate_on_a_folder_says_folder_not_missing_file(tmp_path: Path) -> None:
    with pytest.raises(TrajectoryError, match="is a folder, not a trajectory file"):
        read_tum(tmp_path)
    with pytest.raises(TrajectoryError, match="no such trajectory file"):
        read_tum(tmp_path / "nothing.txt")


def test_record_into_an_existing_recording_suggests_no_missing_flag(tmp_path: Path) -> None:
    with RecordingWriter(tmp_path / "rec", CAL) as w:
        w.write(frames(CAL, 1)[0])
    with pytest.raises(RecordingError) as info:
        RecordingWriter(tmp_path / "rec", CAL)
    assert "allow overwriting" not in str(info.value)
    assert "delete it first" in str(info.value)
    with pytest.raises(RecordingError, match="pass --overwrite to replace it"):
        RecordingWriter(tmp_path / "rec", CAL, overwrite_option="--overwrite")


def test_torn_mask_index_is_said_once_with_the_count(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    src = frames(CAL, 8)
    rec = tmp_path / "rec"
    with RecordingWriter(rec, CAL, encoding="gray8") as w:
        for f in src:
            w.write(f)
    # An interrupted recording: the last 5 frame rows never committed, their masks did.
    lines = (rec / "frames.csv").read_text().splitlines(keepends=True)
    (rec / "frames.csv").write_text("".join(lines[:-5]))
    caplog.set_level(logging.WARNING)
    with RecordingReader(rec) as r:
        assert len(r) == 3
        assert [f.t_ns for f in r] == [f.t_ns for f in src[:3]]
    warnings = [rec_.getMessage() for rec_ in caplog.records if "mask row" in rec_.getMessage()]
    assert len(warnings) == 1, warnings
    assert "dropping 5 mask row(s) (rows 5..9)" in warnings[0]


def test_calibration_yaml_syntax_error_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "calibration.yaml"
    save_calibration(path, CAL)
    text = path.read_text().splitlines()
    text.insert(3, "  broken: [1, 2")  # line 4: an unclosed flow sequence
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(CalibrationError) as info:
        load_calibration(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: not valid YAML: line ")
    line = int(msg.split("line ")[1].split(maxsplit=1)[0])
    assert 4 <= line <= 6  # PyYAML notices where the sequence should have closed
    assert "\n" not in msg
    path.write_text("format: edge.calibration/1\nleft: {width: 3\n  : : :\n")
    with pytest.raises(CalibrationError, match=r"not valid YAML: line \d+ column \d+: "):
        load_calibration(path)


def test_euroc_sensor_yaml_error_line_counts_the_yaml_directive(tmp_path: Path) -> None:
    path = tmp_path / "sensor.yaml"
    path.write_text("%YAML:1.0\nresolution: [752, 480]\nintrinsics: [1, 2\nT_BS: {}\n")
    with pytest.raises(RecordingError, match=r"not valid YAML: line 4 column"):
        load_sensor_yaml(path)


def test_listen_plot_folder_fails_before_listening(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import time

    from edge.publish.listen_cmd import main as listen_main

    t0 = time.monotonic()
    rc = listen_main(["--plot", str(tmp_path), "--timeout", "30", "--connect",
                      "tcp/127.0.0.1:1"])
    assert rc == 2
    assert time.monotonic() - t0 < 5.0  # not after a 30 s session
    err = capsys.readouterr().err
    assert "--plot names a folder" in err and "Traceback" not in err
    assert not list(tmp_path.glob("*.part"))


def test_listen_plot_without_matplotlib_fails_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from edge.publish.listen_cmd import main as listen_main

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    rc = listen_main(["--plot", str(tmp_path / "t.png"), "--timeout", "30"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--plot needs matplotlib, which is not installed" in err
    assert "Traceback" not in err and err.count("\n") == 1
