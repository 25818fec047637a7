"""A miniature sysfs tree (``class/video4linux`` -> USB interface -> USB device) in a folder."""

from __future__ import annotations

from pathlib import Path


def add_video_node(sysfs: Path, n: int, *, bus: int, address: int, index: int = 0,
                   name: str = "MYNT EYE: MYNT-EYE-D1000") -> None:
    """Add ``videoN`` for the USB device at (bus, address), like uvcvideo does."""
    usb_dir = sysfs / "devices" / "pci0000:00" / f"usb{bus}" / f"{bus}-{address}"
    interface = usb_dir / f"{bus}-{address}:1.{n}"
    interface.mkdir(parents=True, exist_ok=True)
    (usb_dir / "busnum").write_text(f"{bus}\n")
    (usb_dir / "devnum").write_text(f"{address}\n")
    node = sysfs / "class" / "video4linux" / f"video{n}"
    node.mkdir(parents=True)
    (node / "device").symlink_to(interface)
    (node / "index").write_text(f"{index}\n")
    (node / "name").write_text(name + "\n")
