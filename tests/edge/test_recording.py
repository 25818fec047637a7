"""Native recording: writer → reader round trip, determinism, crash safety, validation errors."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from edge.errors import CalibrationError, RecordingError, TrajectoryError
from edge.record.writer import RECORDING_FILES, RecordingWriter
from edge.sources.recording import RecordingReader
from edge.types import StereoFrame
from tests.edge.stereo_fixtures import distorted_calibration, frames, rectified_calibration

CAL = rectified_calibration()


def write(path: Path, items: list[StereoFrame], **kw: object) -> Path:
    with RecordingWriter(path, CAL, **kw) as w:  # type: ignore[arg-type]
        for f in items:
            w.write(f)
    return path


@pytest.mark.parametrize("encoding", ["png", "gray8", "yuyv"])
def test_lossless_round_trip_keeps_frames_and_truth(tmp_path: Path, encoding: str) -> None:
    src = frames(CAL, 4)
    rec = write(tmp_path / "rec", src, encoding=encoding, rate_hz=20.0)
    with RecordingReader(rec) as r:
        assert len(r) == 4 and r.rate_hz == 20.0 and r.encoding == encoding
        got = list(r)
    for a, b in zip(src, got, strict=True):
        assert b.index == a.index and b.t_ns == a.t_ns
        assert b.left.flags.c_contiguous and b.left.dtype == np.uint8
        np.testing.assert_array_equal(b.left, a.left)
        np.testing.assert_array_equal(b.right, a.right)
        np.testing.assert_array_equal(b.gt_mask, a.gt_mask)
        assert b.gt_T_world_cam is not None and a.gt_T_world_cam is not None
        np.testing.assert_allclose(b.gt_T_world_cam, a.gt_T_world_cam, atol=1e-8)
        np.testing.assert_array_equal(b.imu, a.imu)


def test_jpeg_is_close_and_quality_sets_size(tmp_path: Path) -> None:
    src = frames(CAL, 2, with_truth=False)
    hi = write(tmp_path / "q95", src, encoding="jpeg", jpeg_quality=95)
    lo = write(tmp_path / "q50", src, encoding="jpeg", jpeg_quality=50)
    assert (hi / "frames.bin").stat().st_size > (lo / "frames.bin").stat().st_size
    with RecordingReader(hi) as r:
        f = r[1]
    assert np.abs(f.left.astype(int) - src[1].left).mean() < 2.0
    assert f.gt_mask is None and f.gt_T_world_cam is None and f.imu is None


def test_imu_goes_to_the_frame_it_precedes(tmp_path: Path) -> None:
    src = frames(CAL, 3)
    with RecordingReader(write(tmp_path / "r", src, encoding="gray8")) as r:
        for f in r:
            prev = r.t_ns[f.index - 1] if f.index else -1
            assert f.imu is not None and len(f.imu) == 10
            assert np.all(f.imu[:, 0] > prev) and np.all(f.imu[:, 0] <= f.t_ns)


def test_same_frames_give_identical_bytes(tmp_path: Path) -> None:
    src = frames(CAL, 3)
    meta = {"scene": "unit", "seed": np.int64(7), "scale": 0.1, "size": np.array([3, 4])}
    a = write(tmp_path / "a", src, rate_hz=1 / 3, metadata=meta)
    b = write(tmp_path / "b", src, rate_hz=1 / 3, metadata=meta)
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    assert set(names) == set(RECORDING_FILES)
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    text = (a / "recording.yaml").read_text()
    assert "rate_hz: 0.3333333333333333" in text
    with RecordingReader(a) as r:
        assert r.metadata == {"scene": "unit", "seed": 7, "scale": 0.1, "size": [3, 4]}


def test_random_access_and_bounds(tmp_path: Path) -> None:
    src = frames(CAL, 5, with_truth=False)
    with RecordingReader(write(tmp_path / "r", src, encoding="gray8")) as r:
        np.testing.assert_array_equal(r[-1].left, src[4].left)
        assert r[3].index == 3 and r[-1].index == 4
        with pytest.raises(IndexError):
            r[5]


def test_refuses_to_overwrite_unless_asked(tmp_path: Path) -> None:
    write(tmp_path / "r", frames(CAL, 2, with_truth=False))
    with pytest.raises(RecordingError, match="already holds a recording"):
        RecordingWriter(tmp_path / "r", CAL)
    write(tmp_path / "r", frames(CAL, 1), overwrite=True)
    with RecordingReader(tmp_path / "r") as r:
        assert len(r) == 1


def test_stored_rectification_and_distorted_calibration_round_trip(tmp_path: Path) -> None:
    from edge.calib.rectify import Rectifier

    cal = distorted_calibration(64, 48)
    rect = Rectifier(cal).rectification
    with RecordingWriter(tmp_path / "r", cal, rectification=rect) as w:
        w.write(frames(cal, 1, with_truth=False)[0])
    with RecordingReader(tmp_path / "r") as r:
        assert r.calibration.left == cal.left and r.calibration.right == cal.right
        np.testing.assert_array_equal(r.calibration.T_right_left, cal.T_right_left)
        np.testing.assert_array_equal(r.calibration.T_body_left, cal.T_body_left)
        assert r.rectification is not None
        np.testing.assert_array_equal(r.rectification.P_right, rect.P_right)


# --- crash safety -----------------------------------------------------------------------------


def _record(tmp_path: Path) -> tuple[Path, list[StereoFrame]]:
    src = frames(CAL, 4)
    return write(tmp_path / "r", src, encoding="png"), src


def _rows(rec: Path, name: str) -> list[str]:
    return (rec / name).read_text().splitlines(keepends=True)


def test_torn_index_row_is_dropped(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    rec, src = _record(tmp_path)
    rows = _rows(rec, "frames.csv")
    (rec / "frames.csv").write_text("".join(rows[:-1]) + rows[-1][:5])  # torn mid-row
    with caplog.at_level(logging.WARNING), RecordingReader(rec) as r:
        got = list(r)
    assert [f.t_ns for f in got] == [f.t_ns for f in src[:3]]
    np.testing.assert_array_equal(got[-1].left, src[2].left)
    assert "torn last row" in caplog.text


def test_record_torn_mid_bytes_is_dropped(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    rec, src = _record(tmp_path)
    _t, off, size = (int(v) for v in _rows(rec, "frames.csv")[-1].split(","))
    with (rec / "frames.bin").open("r+b") as fh:
        fh.truncate(off + size // 2)  # killed while the last record's bytes were written
    with caplog.at_level(logging.WARNING), RecordingReader(rec) as r:
        assert len(r) == 3 and r[-1].t_ns == src[2].t_ns
    assert "past the data file" in caplog.text


def test_interrupted_before_the_frame_row(tmp_path: Path) -> None:
    """Mask, pose and IMU of a frame whose index row never came: the frame is just absent."""
    rec, _ = _record(tmp_path)
    rows = _rows(rec, "frames.csv")
    (rec / "frames.csv").write_text("".join(rows[:-1]))
    gt = _rows(rec, "groundtruth.txt")
    (rec / "groundtruth.txt").write_text("".join(gt) + gt[-1][:20])
    with RecordingReader(rec) as r:
        got = list(r)
    assert len(got) == 3
    assert got[2].gt_mask is not None and got[2].gt_T_world_cam is not None


# --- validation errors: one line naming the file ----------------------------------------------


def _corrupt(rec: Path, name: str, text: str) -> None:
    (rec / name).write_text(text)


@pytest.mark.parametrize(
    ("name", "text", "match"),
    [
        ("recording.yaml", "format: edge.recording/9\n", "recording.yaml: format is"),
        ("recording.yaml", "format: edge.recording/1\nframe_encoding: h264\nwidth: 160\n",
         "frame_encoding 'h264'"),
        ("recording.yaml", "format: edge.recording/1\nframe_encoding: png\nwidth: 160\n"
         "height: 100\n", "image size 160x100 differs from calibration"),
        ("recording.yaml", "format: [\n", "recording.yaml: not valid YAML"),
        ("frames.csv", "t,offset,size\n", "frames.csv: first line must be the header"),
        ("frames.csv", "t_ns,offset,size\n1,0,x\n", "frames.csv: row 2: expected three integers"),
        ("frames.csv", "t_ns,offset,size\n5,0,10\n4,10,10\n", "row 3: t_ns 4 is not after"),
        ("frames.csv", "t_ns,offset,size\n1,0,10\n2,999999999,10\n3,0,10\n",
         "row 3: bytes .* lie outside the data file"),
        ("masks.csv", "t_ns,offset,size\n1234,0,10\n", "masks.csv: row 2: t_ns 1234 matches no"),
        ("imu.csv", "t_ns,gx,gy,gz,ax,ay,az\n1,2,3\n", "imu.csv: row 2: expected 't_ns' and 6"),
    ],
)
def test_malformed_files_raise_one_clear_error(tmp_path: Path, name: str, text: str,
                                               match: str) -> None:
    rec, _ = _record(tmp_path)
    _corrupt(rec, name, text)
    with pytest.raises(RecordingError, match=match) as info:
        RecordingReader(rec)
    assert "\n" not in str(info.value) and str(rec) in str(info.value)


def test_missing_pieces_are_named(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="no such recording folder"):
        RecordingReader(tmp_path / "nope")
    rec, _ = _record(tmp_path)
    (rec / "frames.bin").unlink()
    with pytest.raises(RecordingError, match=r"frames\.bin: missing data file"):
        RecordingReader(rec)
    (rec / "calibration.yaml").unlink()
    with pytest.raises(CalibrationError, match=r"calibration\.yaml: no such calibration file"):
        RecordingReader(rec)


def test_bad_groundtruth_and_corrupt_record(tmp_path: Path) -> None:
    rec, _ = _record(tmp_path)
    _corrupt(rec, "groundtruth.txt", "1.0 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n")
    with pytest.raises(TrajectoryError, match=r"groundtruth\.txt: line 2"):
        RecordingReader(rec)
    (rec / "groundtruth.txt").unlink()
    with (rec / "frames.bin").open("r+b") as fh:
        fh.write(b"\0" * 64)  # overwrite the first PNG's signature
    with RecordingReader(rec) as r, pytest.raises(RecordingError, match=r"frame 0 .*corrupt png"):
        r[0]


def test_closing_while_a_frame_still_views_the_data_is_safe(tmp_path: Path) -> None:
    """A record can be read without a copy (gray8), or be in flight in the runtime's worker
    thread, when the run stops: closing the reader must neither fail nor break that frame."""
    cal = rectified_calibration(32, 24)
    written = list(frames(cal, 2, with_truth=False))
    with RecordingWriter(tmp_path / "r", cal, encoding="gray8") as w:
        for f in written:
            w.write(f)
    reader = RecordingReader(tmp_path / "r")
    raw = reader._frames.view(0, 32)  # a zero-copy view into the memory map
    expected = raw.copy()
    reader.close()
    assert np.array_equal(raw, expected)
