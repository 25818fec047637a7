"""Find a MYNT EYE D-series camera (D1000-120 / D1000-50) on the USB bus with pyusb.

The camera enumerates as two USB devices:

* the video chip, an eYs3D (Etron) "PUMA" UVC device, ``1e4e:0120``; the kernel's ``uvcvideo``
  driver turns it into ``/dev/videoN`` nodes, which :mod:`edge.sources.mynteye` opens;
* the IMU, an STMicro HID device, ``0483:5720``.

:func:`find_mynteye` lists the video chips, pairs each with the IMU on the same hub, checks
that this user may open the device (the udev rule ``deploy/udev/99-edge-slam.rules`` grants it),
and maps it to its V4L2 capture node through sysfs (:func:`find_video_nodes`). Every failure is a
:class:`~edge.errors.SourceError` with one line that says what to do.

pyusb is an optional dependency (extra ``camera``) and needs libusb-1.0 for its real backend; tests
pass their own ``usb.backend.IBackend``.
"""

from __future__ import annotations

import errno
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from edge.errors import SourceError

logger = logging.getLogger(__name__)

UDEV_RULE = "deploy/udev/99-edge-slam.rules"
"""Where the udev rule that grants camera access lives in this repository (see deploy/README.md)."""

SPEED_NAMES = {1: "USB 1.0 low speed", 2: "USB 1.1 full speed", 3: "USB 2.0 high speed",
               4: "USB 3.0 SuperSpeed", 5: "USB 3.1 SuperSpeed+"}
SPEED_HIGH = 3
"""pyusb's ``usb.util.SPEED_HIGH``: USB 2.0. ``SPEED_SUPER`` (4) and above are USB 3."""


@dataclass(frozen=True)
class UsbId:
    """A USB vendor:product pair and what it is."""

    vendor_id: int
    product_id: int
    description: str

    def __str__(self) -> str:
        return f"{self.vendor_id:04x}:{self.product_id:04x}"


MYNTEYE_VIDEO = UsbId(0x1E4E, 0x0120, "MYNT EYE D1000 video chip (eYs3D)")
MYNTEYE_IMU = UsbId(0x0483, 0x5720, "MYNT EYE D1000 IMU (STMicro HID)")


class CameraNotFoundError(SourceError):
    """No camera of the requested kind is connected (or visible to this process)."""


class CameraPermissionError(SourceError):
    """The camera is there but this user may not open it (udev rule missing)."""


@dataclass(frozen=True)
class UsbDeviceInfo:
    """What the USB bus says about one device.

    ``speed`` uses pyusb's codes (3 = USB 2.0 high speed, 4 = USB 3.0 SuperSpeed, None = unknown).
    ``serial``/``product``/``manufacturer``: the string descriptors, None when there are none.
    """

    vendor_id: int
    product_id: int
    bus: int | None
    address: int | None
    port_numbers: tuple[int, ...]
    speed: int | None
    serial: str | None = None
    product: str | None = None
    manufacturer: str | None = None

    @property
    def node(self) -> str:
        """The usbfs node libusb opens, e.g. ``/dev/bus/usb/002/005``."""
        if self.bus is None or self.address is None:
            return "(unknown usbfs node)"
        return f"/dev/bus/usb/{self.bus:03d}/{self.address:03d}"

    @property
    def is_usb3(self) -> bool | None:
        """True for SuperSpeed or faster, False for USB 2.0 and slower, None if unknown."""
        if self.speed is None or self.speed == 0:
            return None
        return self.speed > SPEED_HIGH

    def describe(self) -> str:
        speed = SPEED_NAMES.get(self.speed or 0, "unknown speed")
        return (f"{self.vendor_id:04x}:{self.product_id:04x} at bus {self.bus} "
                f"address {self.address} ({speed})")


@dataclass(frozen=True)
class MyntEyeDevice:
    """One MYNT EYE camera: its video chip, its IMU (None if not seen), its V4L2 capture nodes."""

    video: UsbDeviceInfo
    imu: UsbDeviceInfo | None
    video_nodes: tuple[Path, ...]


def _import_usb() -> Any:
    try:
        import usb.core
        import usb.util
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise SourceError(
            "USB camera support needs pyusb: pip install 'edge-slam[camera]'"
        ) from exc
    return usb


def _is_permission_error(exc: BaseException) -> bool:
    code = getattr(exc, "errno", None)
    return code in (errno.EACCES, errno.EPERM)


def _read_strings(usb: Any, dev: Any, info: UsbDeviceInfo, what: UsbId) -> UsbDeviceInfo:
    """Open the device to read its string descriptors: this is the permission check.

    Raises :class:`CameraPermissionError` when the usbfs node may not be opened.
    """
    try:
        langids = usb.util.get_langids(dev)
    except usb.core.USBError as exc:
        if _is_permission_error(exc):
            raise CameraPermissionError(
                f"{what.description} {what} found at {info.node} but permission denied: install "
                f"the udev rule {UDEV_RULE} (see deploy/README.md), then re-plug the camera"
            ) from exc
        logger.warning("%s: cannot read string descriptors (%s)", info.node, exc)
        return info
    strings: dict[str, str | None] = {}
    try:
        for key, index in (("serial", dev.iSerialNumber), ("product", dev.iProduct),
                           ("manufacturer", dev.iManufacturer)):
            strings[key] = usb.util.get_string(dev, index, langids[0]) if langids else None
    except (usb.core.USBError, ValueError) as exc:
        logger.warning("%s: cannot read string descriptors (%s)", info.node, exc)
    finally:
        usb.util.dispose_resources(dev)
    return UsbDeviceInfo(info.vendor_id, info.product_id, info.bus, info.address,
                         info.port_numbers, info.speed, **strings)


def _describe(dev: Any) -> UsbDeviceInfo:
    ports = getattr(dev, "port_numbers", None) or ()
    return UsbDeviceInfo(
        vendor_id=int(dev.idVendor), product_id=int(dev.idProduct), bus=dev.bus,
        address=dev.address, port_numbers=tuple(int(p) for p in ports), speed=dev.speed,
    )


def list_usb_devices(what: UsbId, backend: Any = None, check_access: bool = True
                     ) -> list[UsbDeviceInfo]:
    """Every connected device with ``what``'s ids, sorted by (bus, address).

    ``backend`` is a pyusb backend (None: libusb-1.0, then the others pyusb knows). With
    ``check_access`` each device is opened once to read its strings, so a missing udev rule is
    reported here (:class:`CameraPermissionError`) rather than as an obscure failure later.
    Raises :class:`~edge.errors.SourceError` when pyusb has no backend (libusb missing).
    """
    usb = _import_usb()
    try:
        found = usb.core.find(find_all=True, backend=backend,
                              idVendor=what.vendor_id, idProduct=what.product_id)
        devices = list(found)
    except usb.core.NoBackendError as exc:
        raise SourceError(
            "USB: pyusb found no libusb backend; install libusb-1.0 "
            "(Debian/Ubuntu: apt-get install libusb-1.0-0)"
        ) from exc
    infos = []
    for dev in devices:
        info = _describe(dev)
        infos.append(_read_strings(usb, dev, info, what) if check_access else info)
    return sorted(infos, key=lambda d: (d.bus or 0, d.address or 0))


def _shared_prefix(a: tuple[int, ...], b: tuple[int, ...]) -> int:
    n = 0
    for x, y in zip(a, b, strict=False):
        if x != y:
            break
        n += 1
    return n


def pair_imu(video: UsbDeviceInfo, imus: list[UsbDeviceInfo]) -> UsbDeviceInfo | None:
    """The IMU that sits behind the same hub as ``video``: same bus, longest shared port path."""
    same_bus = [imu for imu in imus if imu.bus == video.bus]
    if not same_bus:
        return None
    best = max(same_bus, key=lambda imu: _shared_prefix(imu.port_numbers, video.port_numbers))
    shared = _shared_prefix(best.port_numbers, video.port_numbers)
    if video.port_numbers and shared < len(video.port_numbers) - 1:
        return None
    return best


def find_video_nodes(device: UsbDeviceInfo, sysfs_root: Path = Path("/sys"),
                     dev_root: Path = Path("/dev")) -> tuple[Path, ...]:
    """The V4L2 *capture* nodes (``/dev/videoN``) the kernel made for ``device``, sorted by N.

    Reads ``<sysfs>/class/video4linux/videoN/device`` (a link to the USB interface, whose parent
    holds ``busnum``/``devnum``) and keeps the nodes whose ``index`` is 0: UVC devices also create
    metadata nodes, which deliver no images.
    """
    class_dir = sysfs_root / "class" / "video4linux"
    if not class_dir.is_dir():
        return ()
    nodes: list[tuple[int, Path]] = []
    for entry in class_dir.iterdir():
        try:
            interface = (entry / "device").resolve(strict=True)
            usb_dir = interface.parent
            bus = int((usb_dir / "busnum").read_text().strip())
            address = int((usb_dir / "devnum").read_text().strip())
            index_file = entry / "index"
            index = int(index_file.read_text().strip()) if index_file.exists() else 0
        except (OSError, ValueError):
            continue
        if (bus, address) != (device.bus, device.address) or index != 0:
            continue
        suffix = entry.name.removeprefix("video")
        if suffix.isdigit():
            nodes.append((int(suffix), dev_root / entry.name))
    return tuple(path for _, path in sorted(nodes))


def find_mynteye(backend: Any = None, sysfs_root: Path = Path("/sys"),
                 dev_root: Path = Path("/dev")) -> list[MyntEyeDevice]:
    """Every MYNT EYE D-series camera on the bus, in (bus, address) order.

    Raises :class:`CameraNotFoundError` (one line, with what to check) when there is none,
    :class:`CameraPermissionError` when one is there but may not be opened, and
    :class:`~edge.errors.SourceError` when libusb is missing.
    """
    videos = list_usb_devices(MYNTEYE_VIDEO, backend)
    if not videos:
        imus = list_usb_devices(MYNTEYE_IMU, backend, check_access=False)
        hint = (f"its IMU {MYNTEYE_IMU} is there, so the video chip did not enumerate: "
                "re-plug the camera" if imus else "is it plugged in (USB 3 port, data cable)?")
        raise CameraNotFoundError(
            f"no MYNT EYE camera found: no USB device {MYNTEYE_VIDEO} "
            f"({MYNTEYE_VIDEO.description}); {hint}"
        )
    imus = list_usb_devices(MYNTEYE_IMU, backend)
    cameras = []
    for video in videos:
        imu = pair_imu(video, imus)
        if imu is None:
            logger.warning("MYNT EYE %s: no IMU %s on the same hub", video.describe(), MYNTEYE_IMU)
        nodes = find_video_nodes(video, sysfs_root, dev_root)
        cameras.append(MyntEyeDevice(video, imu, nodes))
        logger.info("MYNT EYE: %s, serial %s, video nodes %s", video.describe(), video.serial,
                    ", ".join(str(n) for n in nodes) or "none")
    return cameras
