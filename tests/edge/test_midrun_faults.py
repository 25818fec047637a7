"""Faults inside a recording (issue 11): damaged frames, a missing right image, left and right
out of step: skipped and counted, said once, and the replay goes on to the end."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import pytest

from edge.record.euroc_writer import write_euroc
from edge.run_cmd import main
from edge.sources.euroc import EurocReader
from edge.sources.recording import RecordingReader, read_index
from edge.trajectory import read_tum
from tests.edge.slam.recording_fixture import render


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return render(tmp_path_factory.mktemp("rec") / "easy_dragon", frames=8)


def _damage_frame(rec: Path, i: int) -> None:
    _t, off, size = read_index(rec / "frames.csv", (rec / "frames.bin").stat().st_size)
    with open(rec / "frames.bin", "r+b") as fh:
        fh.seek(int(off[i]))
        fh.write(b"\x00" * int(size[i]))  # the frame's PNG bytes are gone


def _count(caplog: pytest.LogCaptureFixture, words: str) -> int:
    return sum(words in r.getMessage() for r in caplog.records)


def test_damaged_frames_are_skipped_counted_and_the_replay_goes_on(
    recording: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture,
    capsys: pytest.CaptureFixture[str],
) -> None:
    rec = tmp_path / "rec"
    shutil.copytree(recording, rec)
    _damage_frame(rec, 3)
    _damage_frame(rec, 5)
    with RecordingReader(rec) as r:
        t_all = [int(t) for t in r.t_ns]
    caplog.set_level(logging.WARNING)
    traj = tmp_path / "t.txt"
    assert main(["--replay", str(rec), "--trajectory", str(traj), "--no-publish",
                 "--mask", "none"]) == 0
    got = read_tum(traj).t_ns.tolist()
    assert got == [t for i, t in enumerate(t_all) if i not in (3, 5)]  # all the others tracked
    assert _count(caplog, "skipping it (damaged frames are skipped and counted)") == 1
    assert _count(caplog, "skipped 2 damaged frame(s) of 8 (first: frame 3)") == 1
    assert "replayed 6 frames" in capsys.readouterr().out


def test_reader_index_access_still_names_the_damaged_frame(recording: Path,
                                                           tmp_path: Path) -> None:
    rec = tmp_path / "rec"
    shutil.copytree(recording, rec)
    _damage_frame(rec, 2)
    with RecordingReader(rec) as r:
        from edge.errors import RecordingError

        with pytest.raises(RecordingError, match=r"frame 2 \(t_ns \d+\)"):
            r[2]
        assert len(list(r)) == 7 and r.skipped.count == 1


def test_a_cut_recording_replays_up_to_its_last_whole_frame(recording: Path,
                                                           tmp_path: Path) -> None:
    rec = tmp_path / "rec"
    shutil.copytree(recording, rec)
    data = (rec / "frames.bin").read_bytes()
    (rec / "frames.bin").write_bytes(data[: len(data) - 100])  # last frame cut short
    traj = tmp_path / "t.txt"
    assert main(["--replay", str(rec), "--trajectory", str(traj), "--no-publish",
                 "--mask", "none"]) == 0
    assert len(read_tum(traj)) == 7


def test_euroc_missing_right_image_and_out_of_step_pairs(
    recording: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with RecordingReader(recording) as src:
        frames = list(src)
        write_euroc(tmp_path / "eu", frames, src.calibration)
    mav0 = tmp_path / "eu" / "mav0"
    right = [mav0 / "cam1" / "data" / f"{f.t_ns}.png" for f in frames]
    right[2].unlink()  # listed in cam1/data.csv, file gone
    # right camera one image out of step: its frame 6 carries another timestamp
    right[6].rename(right[6].with_name("999.png"))
    rows = (mav0 / "cam1" / "data.csv").read_text().splitlines()
    rows[7] = "999," + "999.png"  # header is row 0
    rows.insert(2, rows.pop(7))  # after t=0: timestamps keep increasing
    (mav0 / "cam1" / "data.csv").write_text("\n".join(rows) + "\n")
    caplog.set_level(logging.WARNING)
    traj = tmp_path / "t.txt"
    assert main(["--replay", str(tmp_path / "eu"), "--trajectory", str(traj), "--no-publish",
                 "--mask", "none"]) == 0
    want = [f.t_ns for i, f in enumerate(frames) if i not in (2, 6)]
    assert read_tum(traj).t_ns.tolist() == want
    assert _count(caplog, "1 listed image(s) missing (first at line 5)") == 1
    # frame 2's left, frame 6's left and the right image at t=999 have no partner
    assert _count(caplog, "skipped 3 images without a partner of equal timestamp") == 1
    assert len(EurocReader(tmp_path / "eu")) == 6
