"""A pyusb backend that presents a MYNT EYE D1000 (video chip + IMU) without any hardware.

It implements the parts of ``usb.backend.IBackend`` that device discovery uses: enumeration, the
device descriptor, opening the device (optionally refused, like a usbfs node without the udev rule)
and control transfers for the string descriptors (GET_DESCRIPTOR, type STRING).

Descriptor values follow what the camera is known to report: ids 1e4e:0120 (eYs3D video, USB 3,
class 0xEF/0x02/0x01 = interface association, as UVC devices use) and 0483:5720 (STMicro HID IMU,
full speed, class 0 = per interface). The string texts are plausible, not confirmed on hardware.
"""

from __future__ import annotations

import errno
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import usb.backend
import usb.core

GET_DESCRIPTOR = 6
DESC_TYPE_STRING = 3
LANGID_EN_US = 0x0409


@dataclass
class FakeDevice:
    """One device on the fake bus."""

    vendor_id: int
    product_id: int
    bus: int
    address: int
    port_numbers: tuple[int, ...]
    speed: int
    bcd_usb: int
    device_class: tuple[int, int, int]
    strings: dict[int, str] = field(default_factory=dict)
    max_packet_size0: int = 64
    accessible: bool = True


def d1000_video(bus: int = 2, address: int = 5, ports: tuple[int, ...] = (1, 3),
                accessible: bool = True, speed: int = 4) -> FakeDevice:
    """The D1000's video chip as it enumerates over USB 3 (speed 4) or USB 2 (speed 3)."""
    return FakeDevice(0x1E4E, 0x0120, bus, address, ports, speed,
                      0x0300 if speed >= 4 else 0x0200, (0xEF, 0x02, 0x01),
                      {1: "MYNT EYE", 2: "MYNT-EYE-D1000", 3: "0610243700090720"},
                      max_packet_size0=9 if speed >= 4 else 64, accessible=accessible)


def d1000_imu(bus: int = 2, address: int = 6, ports: tuple[int, ...] = (1, 4),
              accessible: bool = True) -> FakeDevice:
    """The D1000's IMU: an STMicro HID device at full speed."""
    return FakeDevice(0x0483, 0x5720, bus, address, ports, 2, 0x0200, (0x00, 0x00, 0x00),
                      {1: "STMicroelectronics", 2: "MYNT EYE IMU", 3: "IMU0001"},
                      accessible=accessible)


def other_device(bus: int = 1, address: int = 2) -> FakeDevice:
    """Something else on the bus (a keyboard), which discovery must ignore."""
    return FakeDevice(0x046D, 0xC31C, bus, address, (2,), 1, 0x0110, (0, 0, 0),
                      {1: "Logitech", 2: "USB Keyboard"})


class FakeBackend(usb.backend.IBackend):
    """Serves ``devices`` to ``usb.core.find(backend=...)``."""

    def __init__(self, devices: list[FakeDevice]) -> None:
        super().__init__()
        self.devices = devices
        self.opened: list[FakeDevice] = []

    def enumerate_devices(self) -> Any:
        return iter(self.devices)

    def get_device_descriptor(self, dev: FakeDevice) -> Any:
        cls, sub, proto = dev.device_class
        return SimpleNamespace(
            bLength=18, bDescriptorType=1, bcdUSB=dev.bcd_usb, bDeviceClass=cls,
            bDeviceSubClass=sub, bDeviceProtocol=proto, bMaxPacketSize0=dev.max_packet_size0,
            idVendor=dev.vendor_id, idProduct=dev.product_id, bcdDevice=0x0100,
            iManufacturer=1, iProduct=2, iSerialNumber=3, bNumConfigurations=1,
            address=dev.address, bus=dev.bus, port_number=dev.port_numbers[-1],
            port_numbers=dev.port_numbers, speed=dev.speed,
        )

    def open_device(self, dev: FakeDevice) -> FakeDevice:
        if not dev.accessible:
            raise usb.core.USBError("Access denied (insufficient permissions)", -3, errno.EACCES)
        self.opened.append(dev)
        return dev

    def close_device(self, dev_handle: FakeDevice) -> None:
        return None

    def ctrl_transfer(
            self, dev_handle: FakeDevice, bmRequestType: int, bRequest: int,
                      wValue: int, wIndex: int, data: Any, timeout: int) -> int:
        if bRequest != GET_DESCRIPTOR or (wValue >> 8) != DESC_TYPE_STRING:
            raise usb.core.USBError("Pipe error", -9, errno.EPIPE)
        index = wValue & 0xFF
        if index == 0:
            payload = bytes([4, DESC_TYPE_STRING]) + LANGID_EN_US.to_bytes(2, "little")
        else:
            text = dev_handle.strings[index].encode("utf-16-le")
            payload = bytes([2 + len(text), DESC_TYPE_STRING]) + text
        n = min(len(payload), len(data))
        data[:n] = type(data)("B", payload[:n])
        return n
