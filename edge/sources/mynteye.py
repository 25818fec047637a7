"""``MyntEyeSource``: a MYNT EYE D1000 read as a plain UVC camera with OpenCV.

The camera sends left and right side by side in one frame ("L+R" modes): in every row the first
half is the left image, the second half the right. Modes (per the SDK's documentation):

========================  ===========  ====================
side-by-side size         rate (Hz)    link
========================  ===========  ====================
2560x720 (1280x720/eye)   30           USB 3
1280x480 (640x480/eye)    60, 30       USB 3
2560x720                  5            USB 2
1280x480                  15           USB 2
========================  ===========  ====================

Pixel format YUYV (the grey image is the Y channel, taken without colour conversion) or MJPG
(decoded straight to grey). OpenCV's V4L2 backend opens ``/dev/videoN``; a video file with the
same side-by-side content plays through the same code (``live=False``), which is how the tests and
the docs exercise this path without hardware.

Timestamps (``t_ns``) are on the host's monotonic clock: the first frame is stamped with the time
it arrived; later frames add the frame's own timestamp difference (V4L2 buffer time, or a file's
presentation time) when the backend gives one that increases, else the host arrival time. The
camera's on-board calibration cannot be read without the vendor SDK, so the calibration comes from
a file (:func:`load_mynteye_calibration`), and values that look like the SDK's made-up defaults are
refused.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.calib.io import StereoRectification, load_calibration, load_rectification
from edge.errors import CalibrationError, InputError, SourceError
from edge.sources.base import StereoSource
from edge.sources.frame_clock import FrameClock
from edge.types import GrayImage, StereoCalibration, StereoFrame

logger = logging.getLogger(__name__)

SDK_DEFAULT_FX = 979.8
"""fx of the made-up calibration the MYNT EYE SDK returns when it could not read the device."""


@dataclass(frozen=True)
class Mode:
    """A side-by-side streaming mode: ``width`` is both images together."""

    width: int
    height: int
    fps: int
    usb3: bool

    @property
    def eye_size(self) -> tuple[int, int]:
        """``(width, height)`` of one eye."""
        return (self.width // 2, self.height)

    def __str__(self) -> str:
        return f"{self.width}x{self.height}@{self.fps}"


D1000_MODES: tuple[Mode, ...] = (
    Mode(2560, 720, 30, True), Mode(1280, 480, 60, True), Mode(1280, 480, 30, True),
    Mode(2560, 720, 5, False), Mode(1280, 480, 15, False),
)
DEFAULT_MODE = D1000_MODES[0]
PIXEL_FORMATS = ("yuyv", "mjpg")


class StreamStoppedError(SourceError):
    """The camera stopped delivering frames (unplugged, USB reset, bandwidth)."""


def parse_mode(text: str, usb3: bool | None = None) -> Mode:
    """``"2560x720@30"`` (or ``"1280x480"``: the fastest rate for that size) -> a D1000 mode.

    ``usb3`` (None: unknown) restricts the choice to what the link carries. Raises
    :class:`~edge.errors.InputError` naming ``--resolution`` for anything else.
    """
    size, _, rate = text.strip().lower().partition("@")
    try:
        width, height = (int(v) for v in size.split("x"))
        fps = int(rate) if rate else None
    except ValueError:
        raise InputError(None, f"--resolution {text!r}: expected WIDTHxHEIGHT[@FPS], e.g. "
                         "2560x720@30") from None
    choices = [m for m in D1000_MODES if usb3 is None or m.usb3 == usb3]
    matches = [m for m in choices if (m.width, m.height) == (width, height)
               and (fps is None or m.fps == fps)]
    if not matches:
        link = "" if usb3 is None else (" over USB 3" if usb3 else " over USB 2")
        offered = ", ".join(str(m) for m in choices)
        raise InputError(None, f"--resolution {text}: the MYNT EYE D1000 offers{link} {offered} "
                         "(side-by-side size)")
    return max(matches, key=lambda m: m.fps)


def split_side_by_side(image: GrayImage) -> tuple[GrayImage, GrayImage]:
    """``(h, 2w)`` grey -> left ``(h, w)`` and right ``(h, w)``, each C-contiguous (copies)."""
    if image.ndim != 2 or image.shape[1] % 2:
        raise SourceError(f"side-by-side frame must be 2-D with an even width, got {image.shape}")
    half = image.shape[1] // 2
    return np.ascontiguousarray(image[:, :half]), np.ascontiguousarray(image[:, half:])


def to_gray(raw: NDArray[np.uint8], width: int, height: int) -> GrayImage:
    """Whatever OpenCV delivered -> the ``(height, width)`` grey side-by-side image.

    Handles BGR ``(h, w, 3)``, YUYV ``(h, w, 2)`` or as a raw byte row (Y = even bytes), grey
    ``(h, w)``, and an undecoded MJPG buffer (``CAP_PROP_CONVERT_RGB`` off). The result's size
    is not checked here.
    """
    if raw.ndim == 3 and raw.shape[2] == 3:
        return np.asarray(cv2.cvtColor(raw, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    if raw.ndim == 3 and raw.shape[2] == 2:
        return np.ascontiguousarray(raw[:, :, 0])
    if raw.ndim == 2 and raw.shape[0] > 1:  # grey (its size is checked by the caller)
        return np.ascontiguousarray(raw)
    flat = raw.reshape(-1)
    if flat.size == height * width * 2:
        return np.ascontiguousarray(flat.reshape(height, width, 2)[:, :, 0])
    if flat.size > 2 and flat[0] == 0xFF and flat[1] == 0xD8:
        decoded = cv2.imdecode(flat, cv2.IMREAD_GRAYSCALE)
        if decoded is not None:
            return np.asarray(decoded, dtype=np.uint8)
    raise SourceError(f"camera delivered a frame of shape {raw.shape} that is neither "
                      f"grey/BGR/YUYV ({width}x{height}) nor a JPEG")


def check_not_sdk_default(calibration: StereoCalibration, path: Path) -> None:
    """Refuse the MYNT EYE SDK's made-up calibration (fx = 979.8 when nothing was read)."""
    for side, cam in (("left", calibration.left), ("right", calibration.right)):
        if abs(cam.fx - SDK_DEFAULT_FX) < 0.05:
            raise CalibrationError(
                path, f"{side}.fx = {cam.fx} is the MYNT EYE SDK's made-up default, returned "
                "when the device calibration was not read: export the real one from the camera "
                "(see deploy/README.md)")


def load_mynteye_calibration(path: str | Path, mode: Mode) -> tuple[StereoCalibration,
                                                                   StereoRectification | None]:
    """Load ``--calib FILE`` (``edge.calibration/1``) and check it fits the D1000 in ``mode``."""
    path = Path(path)
    calibration = load_calibration(path)
    check_not_sdk_default(calibration, path)
    if calibration.left.size != mode.eye_size:
        w, h = calibration.left.size
        raise CalibrationError(path, f"calibration is for {w}x{h} per eye but --resolution {mode} "
                               f"gives {mode.eye_size[0]}x{mode.eye_size[1]} per eye")
    return calibration, load_rectification(path)


class MyntEyeSource(StereoSource):
    """Side-by-side stereo frames from an opened ``cv2.VideoCapture`` (or anything like it).

    ``capture`` needs ``read() -> (ok, image)``, ``get(prop)``, ``release()``. ``live`` says it
    is a camera: a failed read is then :class:`StreamStoppedError`; for a file it ends the stream.
    ``rate_hz``: the mode's nominal rate (None: unknown); with it, a live camera counts the
    frames missing between two frames' own times in ``dropped``. Frames are split into
    ``calibration``-sized left/right images, not rectified.
    """

    def __init__(self, capture: Any, calibration: StereoCalibration, *, name: str,
                 live: bool, rectification: StereoRectification | None = None,
                 clock_ns: Callable[[], int] = time.monotonic_ns,
                 rate_hz: float | None = None) -> None:
        self._capture: Any | None = capture
        self._calibration = calibration
        self._rectification = rectification
        self.name = name
        self.live = live
        self._clock = FrameClock(clock_ns, check_drift=live)
        self.rate_hz = rate_hz
        #: Live, with ``rate_hz``: frames the device times say never arrived.
        self.dropped = 0
        self._last_device_ms: float | None = None
        self.frames_read = 0

    @property
    def calibration(self) -> StereoCalibration:
        return self._calibration

    @property
    def rectification(self) -> StereoRectification | None:
        return self._rectification

    def _frame_time_ms(self) -> float | None:
        assert self._capture is not None
        value = float(self._capture.get(cv2.CAP_PROP_POS_MSEC))
        return value if np.isfinite(value) and value >= 0 else None

    def __iter__(self) -> Iterator[StereoFrame]:
        width, height = self._calibration.left.size
        while self._capture is not None:
            ok, raw = self._capture.read()
            if not ok or raw is None:
                if self.live:
                    raise StreamStoppedError(
                        f"{self.name}: stream stopped after {self.frames_read} frames "
                        "(camera unplugged, USB reset or not enough USB bandwidth)")
                return
            gray = to_gray(np.asarray(raw), 2 * width, height)
            if gray.shape != (height, 2 * width):
                raise SourceError(
                    f"{self.name}: frame is {gray.shape[1]}x{gray.shape[0]} but the calibration "
                    f"expects {2 * width}x{height} (two {width}x{height} images side by side)")
            device_ms = self._frame_time_ms()
            self._count_gap(device_ms)
            t_ns = self._clock.stamp(device_ms)
            left, right = split_side_by_side(gray)
            yield StereoFrame(index=self.frames_read, t_ns=t_ns, left=left, right=right)
            self.frames_read += 1

    def _count_gap(self, device_ms: float | None) -> None:
        """A live camera with a known rate: frames missing between two device times (the
        driver's buffers were full) go into ``dropped``."""
        if not self.live or not self.rate_hz or device_ms is None:
            return
        last, self._last_device_ms = self._last_device_ms, device_ms
        if last is None or device_ms <= last:
            return
        missing = round((device_ms - last) * self.rate_hz / 1000.0) - 1
        if missing > 0:
            self.dropped += missing
            logger.debug("%s: %d frames missing before the one at %.1f ms", self.name,
                         missing, device_ms)

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None



def open_capture_v4l2(device: int | str, mode: Mode, pixel_format: str = "yuyv",
                      read_timeout_ms: int = 2000) -> Any:
    """Open ``/dev/videoN`` (or a device path) with V4L2 in ``mode``; verify the mode took.

    YUYV is read raw (no colour conversion); MJPG is decoded to grey by :func:`to_gray`.
    """
    if pixel_format not in PIXEL_FORMATS:
        raise InputError(None, f"--pixel-format {pixel_format}: choose one of "
                         f"{', '.join(PIXEL_FORMATS)}")
    label = f"/dev/video{device}" if isinstance(device, int) else str(device)
    if not Path(label).exists():
        raise SourceError(f"{label}: no such video device (camera unplugged, or another index?)")
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)  # our message says it all
    try:
        capture = cv2.VideoCapture(device, cv2.CAP_V4L2)
    finally:
        cv2.utils.logging.setLogLevel(level)
    if not capture.isOpened():
        raise SourceError(f"{label}: cannot open the camera with V4L2 (in use by another "
                          "program, or not a capture device)")
    capture.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*pixel_format.upper()))
    capture.set(cv2.CAP_PROP_FRAME_WIDTH, mode.width)
    capture.set(cv2.CAP_PROP_FRAME_HEIGHT, mode.height)
    capture.set(cv2.CAP_PROP_FPS, mode.fps)
    capture.set(cv2.CAP_PROP_CONVERT_RGB, 0)
    capture.set(cv2.CAP_PROP_READ_TIMEOUT_MSEC, read_timeout_ms)
    got = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    if got != (mode.width, mode.height):
        capture.release()
        raise SourceError(f"{label}: camera refused {mode} {pixel_format.upper()} "
                          f"(it set {got[0]}x{got[1]}); try another --resolution")
    fps = capture.get(cv2.CAP_PROP_FPS)
    if fps and abs(fps - mode.fps) > 0.5:
        logger.warning("%s: asked for %d Hz, camera reports %.1f Hz", label, mode.fps, fps)
    return capture


def open_side_by_side_file(path: str | Path, calibration: StereoCalibration,
                           rectification: StereoRectification | None = None,
                           clock_ns: Callable[[], int] = time.monotonic_ns) -> MyntEyeSource:
    """A video file holding the camera's side-by-side stream, played as if it were the camera."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such video file")
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise InputError(path, "OpenCV cannot open this video file")
    return MyntEyeSource(capture, calibration, name=str(path), live=False,
                         rectification=rectification, clock_ns=clock_ns)
