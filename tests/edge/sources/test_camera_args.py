"""Opening cameras from command-line options, as edge-slam does, without any camera."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from edge.calib.io import save_calibration
from edge.errors import CalibrationError, EdgeError, InputError, SourceError
from edge.sources import camera_args
from edge.sources.camera_args import (
    add_camera_arguments,
    add_record_arguments,
    open_camera_or_fail,
    recorder_from_args,
)
from edge.sources.mynteye import MyntEyeSource
from edge.sources.reconnect import ReconnectingSource
from edge.sources.replay import open_replay
from edge.sources.usb_discovery import CameraNotFoundError
from tests.edge.sources.fake_sysfs import add_video_node
from tests.edge.sources.fake_usb import FakeBackend, d1000_imu, d1000_video, other_device
from tests.edge.sources.sbs_video import calibration, write_sbs_avi

REPO = Path(__file__).parents[3]


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_camera_arguments(parser)
    add_record_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.fixture
def d1000_calib(tmp_path: Path) -> Path:
    path = tmp_path / "d1000.yaml"
    save_calibration(path, calibration(1280, 720, fx=650.0))
    return path


def test_no_camera_is_one_clear_line() -> None:
    with pytest.raises(CameraNotFoundError) as err:
        open_camera_or_fail(parse("--camera", "usb"), usb_backend=FakeBackend([other_device()]))
    assert str(err.value).startswith("no MYNT EYE camera found") and "\n" not in str(err.value)


def test_edge_slam_camera_usb_on_this_machine_ends_with_one_line() -> None:
    """The real pyusb backend here (libusb or none): no camera -> one error line, exit 2."""
    done = subprocess.run([sys.executable, "-m", "edge.sources.camera_args", "--camera", "usb"],
                          check=False, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("camera check: error: ")
    assert ("no MYNT EYE camera found" in lines[0]) or ("libusb" in lines[0])


def test_found_camera_without_calib_asks_for_it(tmp_path: Path) -> None:
    add_video_node(tmp_path, 2, bus=2, address=5)
    backend = FakeBackend([d1000_video(), d1000_imu()])
    with pytest.raises(InputError, match="--camera usb needs --calib FILE"):
        open_camera_or_fail(parse("--camera", "usb"), usb_backend=backend, sysfs_root=tmp_path)


def test_usb2_link_refuses_a_usb3_mode(d1000_calib: Path) -> None:
    backend = FakeBackend([d1000_video(speed=3), d1000_imu()])
    with pytest.raises(InputError, match="over USB 2 2560x720@5, 1280x480@15"):
        open_camera_or_fail(parse("--camera", "usb", "--calib", str(d1000_calib)),
                            usb_backend=backend, sysfs_root=Path("/nonexistent"))


def test_camera_without_capture_node_names_the_driver(d1000_calib: Path) -> None:
    backend = FakeBackend([d1000_video(), d1000_imu()])
    with pytest.raises(SourceError, match="no V4L2 capture node: is the uvcvideo driver loaded"):
        open_camera_or_fail(parse("--camera", "usb", "--calib", str(d1000_calib)),
                            usb_backend=backend,
                            sysfs_root=Path("/nonexistent"))


def test_found_camera_whose_node_cannot_be_opened(tmp_path: Path, d1000_calib: Path) -> None:
    backend = FakeBackend([d1000_video(), d1000_imu()])
    args = parse("--camera", "usb", "--calib", str(d1000_calib), "--no-reconnect",
                 "--camera-index", str(tmp_path / "video77"))
    with pytest.raises(SourceError, match="video77: no such video device"):
        open_camera_or_fail(args, usb_backend=backend)
    not_a_camera = tmp_path / "not-a-camera"
    not_a_camera.mkdir()
    args.camera_index = str(not_a_camera)
    with pytest.raises(SourceError, match="not-a-camera: cannot open the camera with V4L2"):
        open_camera_or_fail(args, usb_backend=backend)


def test_sdk_default_calibration_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "sdk.yaml"
    base = calibration(1280, 720, fx=979.8)
    save_calibration(path, base)
    backend = FakeBackend([d1000_video(), d1000_imu()])
    add_video_node(tmp_path, 2, bus=2, address=5)
    with pytest.raises(CalibrationError, match="made-up default"):
        open_camera_or_fail(parse("--camera", "usb", "--calib", str(path)), usb_backend=backend,
                            sysfs_root=tmp_path)


def test_unexpected_library_errors_become_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("LIBUSB_ERROR_IO\nwhile enumerating")

    monkeypatch.setattr(camera_args, "find_mynteye", broken)
    with pytest.raises(SourceError) as err:
        open_camera_or_fail(parse("--camera", "usb"))
    assert str(err.value) == ("--camera usb: cannot open the camera: LIBUSB_ERROR_IO while "
                              "enumerating")


def test_oak_options(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="read from the device"):
        open_camera_or_fail(parse("--camera", "oak", "--calib", str(tmp_path / "x.yaml")))
    with pytest.raises(CameraNotFoundError, match="no OAK camera found"):
        open_camera_or_fail(parse("--camera", "oak", "--no-reconnect"))
    with pytest.raises(EdgeError, match="no OAK camera found"):
        open_camera_or_fail(parse("--camera", "oak"))  # wrapped: first open is not retried


def test_video_file_through_the_camera_path_records_and_replays_identically(
        tmp_path: Path) -> None:
    calib_path = tmp_path / "sbs.yaml"
    save_calibration(calib_path, calibration())
    video = write_sbs_avi(tmp_path / "sbs.avi", n=7)
    args = parse("--camera", "usb", "--camera-index", str(video), "--calib", str(calib_path),
                 "--record", str(tmp_path / "rec"), "--record-encoding", "png")
    live = []
    with open_camera_or_fail(args) as source:
        assert isinstance(source, MyntEyeSource)
        recorder = recorder_from_args(args, source, rate_hz=20.0)
        assert recorder is not None
        with recorder:
            for frame in source:
                recorder.write(frame)
                live.append(frame)
    assert len(live) == 7
    with open_replay(tmp_path / "rec") as replay:
        replayed = list(replay)
        assert replay.calibration.left == calibration().left
    assert [f.t_ns for f in replayed] == [f.t_ns for f in live]
    for a, b in zip(live, replayed, strict=True):
        np.testing.assert_array_equal(a.left, b.left)
        np.testing.assert_array_equal(a.right, b.right)


def test_live_sources_are_wrapped_for_reconnection(monkeypatch: pytest.MonkeyPatch,
                                                   tmp_path: Path) -> None:
    calib_path = tmp_path / "sbs.yaml"
    save_calibration(calib_path, calibration())
    video = write_sbs_avi(tmp_path / "sbs.avi", n=2)
    opened = []

    def fake_opener(args: argparse.Namespace, backend: object, sysfs: Path) -> object:
        def open_now() -> MyntEyeSource:
            source = camera_args._file_source(parse("--camera", "usb", "--camera-index",
                                                    str(video), "--calib", str(calib_path)))
            opened.append(source)
            assert isinstance(source, MyntEyeSource)
            return source
        return open_now

    monkeypatch.setattr(camera_args, "_usb_opener", fake_opener)
    wrapped = open_camera_or_fail(parse("--camera", "usb"))
    assert isinstance(wrapped, ReconnectingSource) and len(list(wrapped)) == 2
    plain = open_camera_or_fail(parse("--camera", "usb", "--no-reconnect"))
    assert isinstance(plain, MyntEyeSource) and len(opened) == 2
