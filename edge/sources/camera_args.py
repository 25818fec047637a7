"""Command-line options for live cameras and ``--record``, and the factory that opens them.

``edge/run_cmd.py`` calls :func:`add_camera_arguments` / :func:`add_record_arguments` on its parser
and then :func:`open_camera_or_fail` (for ``--camera``) and :func:`recorder_from_args`. Opening a
camera does, for ``--camera usb`` (MYNT EYE D1000): find it on USB with pyusb, refuse a mode the
link cannot carry, load and check ``--calib``, map it to ``/dev/videoN``, open that with V4L2; for
``--camera oak``: connect through depthai and read the calibration from the device. A camera is
read in its own thread that keeps only the newest frame and counts the ones the front end had no
time for (:class:`~edge.sources.newest.NewestFrames`). Unless ``--no-reconnect``, the source is
wrapped in a :class:`~edge.sources.reconnect.ReconnectingSource`.

``--camera-index`` also accepts a video file holding the side-by-side stream: the whole camera
path runs on it without hardware (``python -m edge.sources.camera_args --help`` shows a check).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from edge.calib.io import load_calibration, load_rectification
from edge.cli_util import run_with_error_boundary, setup_logging
from edge.errors import EdgeError, InputError, SourceError
from edge.record.framecodec import ENCODINGS
from edge.record.writer import RecordingWriter
from edge.sources.base import StereoSource
from edge.sources.mynteye import (
    DEFAULT_MODE,
    PIXEL_FORMATS,
    MyntEyeSource,
    check_not_sdk_default,
    load_mynteye_calibration,
    open_capture_v4l2,
    open_side_by_side_file,
    parse_mode,
)
from edge.sources.newest import NewestFrames
from edge.sources.reconnect import Backoff, ReconnectingSource, SourceEvent
from edge.sources.shutdown import StopFlag
from edge.sources.usb_discovery import UDEV_RULE, CameraPermissionError, find_mynteye

logger = logging.getLogger(__name__)
EventHandler = Callable[[SourceEvent], None]


def add_camera_arguments(parser: argparse.ArgumentParser) -> None:
    """``--camera usb|oak`` and the options that go with it."""
    group = parser.add_argument_group("live camera")
    group.add_argument("--camera", choices=("usb", "oak"),
                       help="usb: MYNT EYE D1000 (UVC); oak: Luxonis OAK-D (depthai)")
    group.add_argument("--camera-index", metavar="N|PATH",
                       help="usb: V4L2 index N (/dev/videoN) or a device path, instead of the one "
                       "found on USB; or a video file with the side-by-side stream (testing)")
    group.add_argument("--resolution", metavar="WxH[@FPS]",
                       help=f"usb: side-by-side mode (default {DEFAULT_MODE}; 1280x480@60|30; "
                       "USB 2: 2560x720@5, 1280x480@15); oak: per-eye size (default 640x400@30)")
    group.add_argument("--pixel-format", choices=PIXEL_FORMATS, default="yuyv",
                       help="usb: YUYV (default) or MJPG (USB 2)")
    group.add_argument("--calib", type=Path, metavar="FILE",
                       help="usb: the camera's calibration, edge.calibration/1 YAML (required)")
    group.add_argument("--oak-device", metavar="ID", help="oak: MX id or IP of the device")
    group.add_argument("--no-reconnect", action="store_true",
                       help="end the run when the camera is lost instead of waiting for it")
    group.add_argument("--max-outage", type=float, metavar="S",
                       help="give up when the camera stays away longer than S seconds")


def add_record_arguments(parser: argparse.ArgumentParser) -> None:
    """``--record DIR`` (any run mode) and ``--record-encoding``."""
    group = parser.add_argument_group("recording")
    group.add_argument("--record", type=Path, metavar="DIR",
                       help="write what the run sees as a native recording (edge.recording/1)")
    group.add_argument("--record-encoding", choices=ENCODINGS, default="jpeg",
                       help="frame encoding of --record (default jpeg)")


def _usb_opener(args: argparse.Namespace, usb_backend: Any, sysfs_root: Path
                ) -> Callable[[], StereoSource]:
    """The function that opens (and after an unplug, reopens) the MYNT EYE for ``args``."""
    index = args.camera_index
    target: int | str | None = int(index) if index is not None and index.isdigit() else index

    def open_usb() -> StereoSource:
        usb3: bool | None = None
        node: int | str
        try:
            cameras = find_mynteye(usb_backend, sysfs_root=sysfs_root)
        except SourceError as exc:
            if target is None or isinstance(exc, CameraPermissionError):
                raise
            logger.warning("%s; opening --camera-index %s anyway", exc, target)
            cameras = []
        if cameras:
            camera = cameras[0]
            usb3 = camera.video.is_usb3
            if len(cameras) > 1 and target is None:
                logger.warning("%d MYNT EYE cameras found; using the one at %s",
                               len(cameras), camera.video.describe())
        mode = parse_mode(args.resolution or str(DEFAULT_MODE), usb3=usb3)
        if args.calib is None:
            raise InputError(None, "--camera usb needs --calib FILE: the MYNT EYE's calibration "
                             "cannot be read without the vendor SDK (see deploy/README.md)")
        calibration, rectification = load_mynteye_calibration(args.calib, mode)
        if target is not None:
            node = target
        elif cameras[0].video_nodes:
            node = str(cameras[0].video_nodes[0])
        else:
            raise SourceError(f"MYNT EYE found on USB ({cameras[0].video.describe()}) but it has "
                              "no V4L2 capture node: is the uvcvideo driver loaded?")
        path = f"/dev/video{node}" if isinstance(node, int) else node
        if os.path.exists(path) and not os.access(path, os.R_OK | os.W_OK):
            raise CameraPermissionError(f"{path}: permission denied; install the udev rule "
                                        f"{UDEV_RULE} (see deploy/README.md) or join group video")
        capture = open_capture_v4l2(node, mode, args.pixel_format)
        return NewestFrames(MyntEyeSource(capture, calibration, name=f"{path} (MYNT EYE D1000)",
                                          live=True, rectification=rectification,
                                          rate_hz=float(mode.fps)), name="MYNT EYE")

    return open_usb


def _file_source(args: argparse.Namespace) -> StereoSource:
    """``--camera usb --camera-index FILE``: the camera path on a recorded side-by-side video."""
    if args.calib is None:
        raise InputError(None, "--camera usb needs --calib FILE, also when playing a video file")
    calibration = load_calibration(args.calib)
    check_not_sdk_default(calibration, args.calib)
    return open_side_by_side_file(args.camera_index, calibration, load_rectification(args.calib))


def _oak_opener(args: argparse.Namespace) -> Callable[[], StereoSource]:
    if args.calib is not None:
        raise InputError(args.calib, "--calib is for --camera usb; the OAK's calibration is read "
                         "from the device")
    size, fps = (640, 400), 30.0
    if args.resolution:
        text, _, rate = args.resolution.lower().partition("@")
        try:
            width, height = (int(v) for v in text.split("x"))
            size, fps = (width, height), float(rate) if rate else fps
        except ValueError:
            raise InputError(None, f"--resolution {args.resolution!r}: expected WxH[@FPS], e.g. "
                             "640x400@30") from None

    def open_oak_now() -> StereoSource:
        from edge.sources.oak import open_oak

        return NewestFrames(open_oak(size, fps, args.oak_device), name="OAK")

    return open_oak_now


def camera_from_args(args: argparse.Namespace, *, on_event: EventHandler | None = None,
                     stop: StopFlag | None = None, usb_backend: Any = None,
                     sysfs_root: Path = Path("/sys")) -> StereoSource:
    """Open the camera ``args`` ask for (``args.camera`` must be set). May raise EdgeError.

    ``on_event`` receives loss/retry/resume events, ``stop`` ends a wait for the camera early.
    ``usb_backend``/``sysfs_root`` are for tests (a pyusb test backend, a fake sysfs tree).
    """
    if args.camera == "usb" and args.camera_index and Path(args.camera_index).is_file():
        return _file_source(args)
    if args.camera == "usb":
        opener = _usb_opener(args, usb_backend, sysfs_root)
    elif args.camera == "oak":
        opener = _oak_opener(args)
    else:
        raise InputError(None, f"--camera {args.camera!r}: choose usb or oak")
    if args.no_reconnect:
        return opener()
    return ReconnectingSource(opener, backoff=Backoff(), max_outage_s=args.max_outage,
                              on_event=on_event, stop=stop,
                              name="MYNT EYE" if args.camera == "usb" else "OAK")


def open_camera_or_fail(args: argparse.Namespace, **kwargs: Any) -> StereoSource:
    """:func:`camera_from_args`, with anything the camera stacks raise made one EdgeError line.

    OpenCV (``cv2.error``), depthai (``RuntimeError``) and the OS (``OSError``) can fail in ways
    no check foresees; the command must still end with one clear line, not a traceback.
    """
    try:
        return camera_from_args(args, **kwargs)
    except EdgeError:
        raise
    except (RuntimeError, OSError, ValueError) as exc:  # cv2.error is an Exception subclass too
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise SourceError(f"--camera {args.camera}: cannot open the camera: {text}") from exc
    except Exception as exc:
        if type(exc).__module__.startswith("cv2"):
            text = " ".join(str(exc).split())
            raise SourceError(f"--camera {args.camera}: OpenCV failed: {text}") from exc
        raise


def recorder_from_args(args: argparse.Namespace, source: StereoSource,
                       rate_hz: float | None = None) -> RecordingWriter | None:
    """The ``--record DIR`` writer for ``source`` (its calibration and rectification), or None.

    ``rate_hz`` (the nominal rate written into recording.yaml) defaults to ``--resolution``'s
    ``@FPS`` when given there.
    """
    if getattr(args, "record", None) is None:
        return None
    resolution = getattr(args, "resolution", None) or ""
    if rate_hz is None and "@" in resolution:
        try:
            rate_hz = float(resolution.rpartition("@")[2])
        except ValueError:
            rate_hz = None
    return RecordingWriter(args.record, source.calibration, encoding=args.record_encoding,
                           rate_hz=rate_hz, rectification=source.rectification,
                           metadata={"origin": f"camera {args.camera}" if getattr(
                               args, "camera", None) else "replay"})


def main(argv: list[str] | None = None) -> int:
    """A camera check: open it as ``edge-slam`` would, read ``--frames`` frames, report."""
    parser = argparse.ArgumentParser(prog="python -m edge.sources.camera_args",
                                     description="Open a camera as edge-slam does and read frames.")
    add_camera_arguments(parser)
    add_record_arguments(parser)
    parser.add_argument("--frames", type=int, default=30, help="frames to read (default 30)")
    args = parser.parse_args(argv)
    setup_logging()
    if args.camera is None:
        parser.error("--camera is required")

    def run() -> int:
        with open_camera_or_fail(args, on_event=lambda e: logger.info("event: %s", e.kind)) as src:
            recorder = recorder_from_args(args, src)
            try:
                n, first, last = 0, None, None
                for frame in src:
                    first = frame.t_ns if first is None else first
                    last = frame.t_ns
                    if recorder is not None:
                        recorder.write(frame)
                    n += 1
                    if n >= args.frames:
                        break
            finally:
                if recorder is not None:
                    recorder.close()
        span = 0.0 if first is None or last is None else (last - first) / 1e9
        rate = f", {(n - 1) / span:.1f} Hz by frame time" if span > 0 else ""
        logger.info("read %d frames of %dx%d per eye%s", n, src.calibration.left.width,
                    src.calibration.left.height, rate)
        return 0

    return run_with_error_boundary(run, "camera check")


if __name__ == "__main__":
    sys.exit(main())
