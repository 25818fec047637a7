"""The outlier log: round trip, crash safety, damage detection."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from edge.record.outlier_log import (
    ENTRY_DTYPE,
    OutlierLogError,
    OutlierLogReader,
    OutlierLogWriter,
)

META = {"camera": {"width": 752, "height": 480, "fx": 458.0, "fy": 458.0, "cx": 376.0,
                   "cy": 240.0, "baseline_m": 0.12}, "mono": False, "source": "test"}


def _write(path: Path, n_frames: int = 3) -> list[dict]:
    rng = np.random.default_rng(0)
    frames = []
    with OutlierLogWriter(path, META) as w:
        for i in range(n_frames):
            n = 5 + i
            T = None
            if i != 1:
                T = np.eye(4)
                T[:3] += 0.01 * i  # any 3x4 top block survives bit-exactly
            rec = dict(
                t_ns=1_403_636_579_763_555_584 + i, frame_index=i, map_id=0,
                state="lost" if T is None else "ok", n_keypoints=100 + i, T_world_cam=T,
                xy=rng.uniform(0, 500, (n, 2)).astype(np.float32),
                point_id=np.arange(n, dtype=np.int64) + 10 * i,
                octave=rng.integers(0, 8, n), inlier=rng.random(n) < 0.7,
                stereo=rng.random(n) < 0.5,
            )
            w.write(**rec)
            frames.append(rec)
    return frames


def test_round_trip_is_exact(tmp_path: Path) -> None:
    path = tmp_path / "o.log"
    written = _write(path)
    r = OutlierLogReader(path)
    assert r.meta == META
    got = r.frames()
    assert len(got) == len(written)
    for g, w in zip(got, written, strict=True):
        assert g.t_ns == w["t_ns"]
        assert g.frame_index == w["frame_index"]
        assert g.state == w["state"]
        assert g.n_keypoints == w["n_keypoints"]
        np.testing.assert_array_equal(g.xy, w["xy"])
        np.testing.assert_array_equal(g.point_id, w["point_id"])
        np.testing.assert_array_equal(g.inlier, w["inlier"])
        np.testing.assert_array_equal(g.entries["octave"], w["octave"])
        if w["T_world_cam"] is None:
            assert g.T_world_cam is None
        else:
            np.testing.assert_array_equal(g.T_world_cam, w["T_world_cam"])
    assert not r.torn


def test_interrupted_file_reads_up_to_the_last_complete_record(tmp_path: Path) -> None:
    path = tmp_path / "o.log"
    _write(path, 3)
    data = path.read_bytes()
    for cut in (1, ENTRY_DTYPE.itemsize + 3, 130):
        path.write_bytes(data[:-cut])
        r = OutlierLogReader(path)
        assert len(r.frames()) == 2
        assert r.torn


def test_flipped_byte_is_detected(tmp_path: Path) -> None:
    path = tmp_path / "o.log"
    _write(path, 2)
    data = bytearray(path.read_bytes())
    data[-10] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(OutlierLogError, match="checksum"):
        OutlierLogReader(path).frames()


def test_not_a_log_is_one_clear_error(tmp_path: Path) -> None:
    p = tmp_path / "x.log"
    p.write_bytes(b"hello world, not a log at all")
    with pytest.raises(OutlierLogError, match=r"x\.log: not an outlier log"):
        OutlierLogReader(p)
    with pytest.raises(OutlierLogError, match="no such outlier log"):
        OutlierLogReader(tmp_path / "missing.log")
