"""MYNT EYE discovery through pyusb, with a test backend presenting the camera's descriptors."""

from __future__ import annotations

from pathlib import Path

import pytest

from edge.errors import SourceError
from edge.sources.usb_discovery import (
    MYNTEYE_IMU,
    MYNTEYE_VIDEO,
    UDEV_RULE,
    CameraNotFoundError,
    CameraPermissionError,
    find_mynteye,
    find_video_nodes,
    list_usb_devices,
)
from tests.edge.sources.fake_sysfs import add_video_node
from tests.edge.sources.fake_usb import FakeBackend, d1000_imu, d1000_video, other_device


def test_finds_the_camera_with_its_imu_strings_and_capture_node(tmp_path: Path) -> None:
    add_video_node(tmp_path, 0, bus=1, address=2, name="Integrated webcam")
    add_video_node(tmp_path, 2, bus=2, address=5, index=0)
    add_video_node(tmp_path, 3, bus=2, address=5, index=1)  # UVC metadata node: no images
    backend = FakeBackend([other_device(), d1000_imu(), d1000_video()])

    cameras = find_mynteye(backend, sysfs_root=tmp_path, dev_root=Path("/dev"))

    assert len(cameras) == 1
    cam = cameras[0]
    assert (cam.video.vendor_id, cam.video.product_id) == (0x1E4E, 0x0120)
    assert (cam.video.bus, cam.video.address) == (2, 5)
    assert cam.video.is_usb3 is True
    assert cam.video.serial == "0610243700090720"
    assert cam.video.product == "MYNT-EYE-D1000"
    assert cam.imu is not None and (cam.imu.vendor_id, cam.imu.product_id) == (0x0483, 0x5720)
    assert cam.video_nodes == (Path("/dev/video2"),)


def test_usb2_link_is_reported_as_not_usb3() -> None:
    [info] = list_usb_devices(MYNTEYE_VIDEO, FakeBackend([d1000_video(speed=3)]))
    assert info.is_usb3 is False
    assert "USB 2.0" in info.describe()


def test_no_camera_is_one_clear_line() -> None:
    with pytest.raises(CameraNotFoundError) as err:
        find_mynteye(FakeBackend([other_device()]), sysfs_root=Path("/nonexistent"))
    message = str(err.value)
    assert "\n" not in message
    assert "no MYNT EYE camera found" in message and "1e4e:0120" in message


def test_imu_without_video_chip_says_to_replug() -> None:
    with pytest.raises(CameraNotFoundError, match="re-plug"):
        find_mynteye(FakeBackend([d1000_imu()]), sysfs_root=Path("/nonexistent"))


def test_missing_permission_points_to_the_udev_rule() -> None:
    backend = FakeBackend([d1000_video(accessible=False), d1000_imu()])
    with pytest.raises(CameraPermissionError) as err:
        find_mynteye(backend, sysfs_root=Path("/nonexistent"))
    message = str(err.value)
    assert UDEV_RULE in message and "/dev/bus/usb/002/005" in message and "\n" not in message
    assert (Path(__file__).parents[3] / UDEV_RULE).is_file()


def test_permission_errors_are_source_errors() -> None:
    assert issubclass(CameraPermissionError, SourceError)
    assert issubclass(CameraNotFoundError, SourceError)


def test_two_cameras_are_listed_in_bus_order_each_with_its_own_imu(tmp_path: Path) -> None:
    backend = FakeBackend([
        d1000_video(bus=3, address=9, ports=(2, 1)), d1000_imu(bus=3, address=10, ports=(2, 2)),
        d1000_video(bus=2, address=5, ports=(1, 3)), d1000_imu(bus=2, address=6, ports=(1, 4)),
    ])
    cameras = find_mynteye(backend, sysfs_root=tmp_path)
    assert [(c.video.bus, c.video.address) for c in cameras] == [(2, 5), (3, 9)]
    assert [c.imu.address if c.imu else None for c in cameras] == [6, 10]
    assert all(c.video_nodes == () for c in cameras)


def test_imu_on_another_hub_is_not_paired() -> None:
    backend = FakeBackend([d1000_video(ports=(1, 3)), d1000_imu(ports=(4,), address=7)])
    [camera] = find_mynteye(backend, sysfs_root=Path("/nonexistent"))
    assert camera.imu is None


def test_video_nodes_sorted_numerically(tmp_path: Path) -> None:
    add_video_node(tmp_path, 10, bus=2, address=5)
    add_video_node(tmp_path, 4, bus=2, address=5)
    [info] = list_usb_devices(MYNTEYE_VIDEO, FakeBackend([d1000_video()]))
    assert find_video_nodes(info, tmp_path, Path("/dev")) == (Path("/dev/video4"),
                                                              Path("/dev/video10"))


def test_ids_are_the_documented_ones() -> None:
    assert str(MYNTEYE_VIDEO) == "1e4e:0120"
    assert str(MYNTEYE_IMU) == "0483:5720"
