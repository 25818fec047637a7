"""The MYNT EYE video path, fed by a video file or a fake capture with the side-by-side stream."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from edge.calib.io import save_calibration
from edge.errors import CalibrationError, InputError
from edge.sources.mynteye import (
    D1000_MODES,
    MyntEyeSource,
    StreamStoppedError,
    load_mynteye_calibration,
    open_side_by_side_file,
    parse_mode,
    split_side_by_side,
    to_gray,
)
from tests.edge.sources.sbs_video import (
    HEIGHT,
    WIDTH,
    calibration,
    left_level,
    right_level,
    sbs_frame,
    write_sbs_avi,
)


class StepClock:
    """A host clock that advances by an odd amount per call (not the frame period)."""

    def __init__(self, start: int = 5_000_000_000, step: int = 12_345_678) -> None:
        self.now = start
        self.step = step

    def __call__(self) -> int:
        value = self.now
        self.now += self.step
        return value


class FakeCapture:
    """Delivers given raw frames with given POS_MSEC values, then fails reads (camera gone)."""

    def __init__(self, frames: list[Any], times_ms: list[float]) -> None:
        self.frames, self.times_ms = frames, times_ms
        self.i = -1
        self.released = False

    def read(self) -> tuple[bool, Any]:
        if self.i + 1 >= len(self.frames):
            return False, None
        self.i += 1
        return True, self.frames[self.i]

    def get(self, prop: int) -> float:
        assert prop == cv2.CAP_PROP_POS_MSEC
        return self.times_ms[self.i] if self.i >= 0 else 0.0

    def release(self) -> None:
        self.released = True


def test_file_stream_splits_left_right_and_stamps_by_frame_time(tmp_path: Path) -> None:
    video = write_sbs_avi(tmp_path / "sbs.avi", n=6, fps=20.0)
    clock = StepClock()
    with open_side_by_side_file(video, calibration(), clock_ns=clock) as source:
        frames = list(source)
    assert [f.index for f in frames] == list(range(6))
    t0 = 5_000_000_000  # host time at the first frame
    assert [f.t_ns for f in frames] == [t0 + i * 50_000_000 for i in range(6)]
    for i, f in enumerate(frames):
        assert f.left.shape == f.right.shape == (HEIGHT, WIDTH)
        assert f.left.dtype == np.uint8 and f.left.flags.c_contiguous
        # flat areas carry the frame's levels (MJPG: within 2 grey levels)
        assert abs(int(np.median(f.left)) - left_level(i)) <= 2
        assert abs(int(np.median(f.right)) - right_level(i)) <= 2
        assert f.left[24, 24] > 240 and f.right[24, 24] < 250  # white square only on the left
        assert f.right[HEIGHT - 24, WIDTH - 24] < 15 and f.left[HEIGHT - 24, WIDTH - 24] > 15


def test_split_is_exact_halves() -> None:
    img = sbs_frame(3)
    left, right = split_side_by_side(img)
    np.testing.assert_array_equal(left, img[:, :WIDTH])
    np.testing.assert_array_equal(right, img[:, WIDTH:])


def test_yuyv_frames_give_the_y_channel_exactly() -> None:
    gray = sbs_frame(2)
    yuyv = np.stack([gray, np.full_like(gray, 128)], axis=-1)  # (h, 2w, 2): Y, U/V
    np.testing.assert_array_equal(to_gray(yuyv, 2 * WIDTH, HEIGHT), gray)
    raw_row = yuyv.reshape(1, -1)  # what V4L2 returns with CONVERT_RGB off on some builds
    np.testing.assert_array_equal(to_gray(raw_row, 2 * WIDTH, HEIGHT), gray)


def test_mjpg_buffer_is_decoded_to_grey() -> None:
    gray = sbs_frame(1)
    ok, jpeg = cv2.imencode(".jpg", gray, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    decoded = to_gray(jpeg.reshape(1, -1), 2 * WIDTH, HEIGHT)
    assert decoded.shape == gray.shape
    assert np.abs(decoded.astype(int) - gray.astype(int)).max() <= 8


def test_live_camera_that_stops_raises_one_clear_line() -> None:
    capture = FakeCapture([sbs_frame(0), sbs_frame(1)], [1000.0, 1033.333])
    source = MyntEyeSource(capture, calibration(), name="/dev/video2 (MYNT EYE D1000)",
                           live=True, clock_ns=StepClock())
    got = []
    with pytest.raises(StreamStoppedError) as err:
        for frame in source:
            got.append(frame)
    assert len(got) == 2
    assert "/dev/video2" in str(err.value) and "stopped after 2 frames" in str(err.value)
    source.close()
    assert capture.released


def test_missing_or_stuck_frame_times_fall_back_to_the_host_clock() -> None:
    clock = StepClock(start=100, step=1000)
    capture = FakeCapture([sbs_frame(i) for i in range(4)], [7.0, 7.0, 7.0, 7.0])
    source = MyntEyeSource(capture, calibration(), name="cam", live=True, clock_ns=clock)
    stamps = []
    with pytest.raises(StreamStoppedError):
        for frame in source:
            stamps.append(frame.t_ns)
    assert stamps == [100, 1100, 2100, 3100]


def test_frame_of_the_wrong_size_is_refused() -> None:
    capture = FakeCapture([np.zeros((HEIGHT, WIDTH), np.uint8)], [0.0])
    source = MyntEyeSource(capture, calibration(), name="cam", live=True)
    with pytest.raises(Exception, match="side by side"):
        next(iter(source))


def test_modes_parse_and_unknown_modes_list_the_offered_ones() -> None:
    assert parse_mode("2560x720@30") == D1000_MODES[0]
    assert parse_mode("1280x480").fps == 60
    assert parse_mode("1280x480", usb3=False).fps == 15
    with pytest.raises(InputError, match="offers over USB 2 2560x720@5, 1280x480@15"):
        parse_mode("2560x720@30", usb3=False)
    with pytest.raises(InputError, match="WIDTHxHEIGHT"):
        parse_mode("720p")


def test_calibration_file_is_loaded_and_checked_against_the_mode(tmp_path: Path) -> None:
    good = tmp_path / "d1000.yaml"
    save_calibration(good, calibration(1280, 720, fx=650.0))
    calib, rect = load_mynteye_calibration(good, parse_mode("2560x720@30"))
    assert calib.left.size == (1280, 720) and rect is None
    with pytest.raises(CalibrationError, match=r"1280x720 per eye but --resolution 1280x480@60"):
        load_mynteye_calibration(good, parse_mode("1280x480@60"))


def test_sdk_made_up_default_calibration_is_an_error(tmp_path: Path) -> None:
    base = calibration(1280, 720, fx=650.0)
    fake = replace(base, left=replace(base.left, fx=979.8, fy=942.8))
    path = tmp_path / "sdk_default.yaml"
    save_calibration(path, replace(fake, rectified=False))
    with pytest.raises(CalibrationError) as err:
        load_mynteye_calibration(path, parse_mode("2560x720@30"))
    assert "made-up default" in str(err.value) and str(path) in str(err.value)


def test_frame_clock_re_anchors_when_the_device_clock_jumps() -> None:
    from edge.sources.frame_clock import FrameClock

    host = iter([10_000_000_000, 10_033_000_000, 10_070_000_000, 10_100_000_000, 10_140_000_000])
    clock = FrameClock(lambda: next(host), check_drift=True)
    assert clock.stamp(500.0) == 10_000_000_000          # anchored at host arrival
    assert clock.stamp(533.333) == 10_033_333_000        # + device interval, not host jitter
    assert clock.stamp(9_000.0) == 10_070_000_000        # 8.5 s jump: re-anchored on the host
    assert clock.stamp(9_033.0) == 10_103_000_000
    assert clock.stamp(None) == 10_140_000_000           # device times gone: host clock
