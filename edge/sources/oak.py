"""``OakSource``: a Luxonis OAK-D's two mono cameras through depthai 3, rectified on the device.

Pipeline (:func:`open_oak`): ``Camera`` nodes on sockets ``CAM_B`` (left) and ``CAM_C`` (right)
-> ``StereoDepth`` -> its ``rectifiedLeft`` / ``rectifiedRight`` outputs -> two host queues.
The pair arrives already rectified, so the source's calibration is the rectified one
(:func:`rectified_calibration`): depthai warps both images onto the *right* camera's intrinsics
(its documented rectification homography is ``M_right · R · M_left⁻¹``) with no distortion, and
the baseline is the calibrated left->right translation. The first frame's own
``ImgTransformation``, when valid, is compared with that and a mismatch is logged as a warning
(a check for real hardware, where the two should agree).

Frames are paired by sequence number (a frame whose partner was dropped is dropped too) and stamped
with depthai's host-synchronised timestamp, which is on the host's steady (monotonic) clock. The
reading half (:class:`OakSource`) works on any two message queues, which is how it is tested
without a device: host-built ``dai.ImgFrame`` objects through ``dai.Pipeline(False)``.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from datetime import timedelta
from typing import Any

import numpy as np

from edge.calib.io import StereoRectification
from edge.errors import SourceError
from edge.sources.base import StereoSource
from edge.sources.mynteye import StreamStoppedError
from edge.sources.usb_discovery import CameraNotFoundError, CameraPermissionError
from edge.types import CameraIntrinsics, GrayImage, StereoCalibration, StereoFrame

logger = logging.getLogger(__name__)

DEFAULT_SIZE = (640, 400)
"""Per-eye output size: the OAK-D's OV9282 (1280x800) binned 2x2."""
UDEV_HINT = ("install the udev rule deploy/udev/99-edge-slam.rules (it covers the OAK's id 03e7), "
             "then re-plug the camera")


def _import_dai() -> Any:
    try:
        import depthai
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise SourceError("OAK support needs depthai 3: pip install 'edge-slam[camera]'") from exc
    return depthai


def timestamp_ns(delta: timedelta) -> int:
    """A depthai timestamp (``timedelta`` since the steady clock's epoch) in integer ns."""
    return ((delta.days * 86_400 + delta.seconds) * 1_000_000 + delta.microseconds) * 1_000


def rectified_calibration(handler: Any, size: tuple[int, int]) -> StereoCalibration:
    """The calibration of depthai's rectified pair at ``size`` (w, h), read from ``handler``.

    ``handler`` is a ``dai.CalibrationHandler`` (``device.readCalibration()``). Both eyes get the
    right camera's intrinsics scaled to ``size``, zero distortion; ``T_right_left`` is a pure
    translation of minus the calibrated baseline (metres) along x.
    """
    dai = _import_dai()
    left_id, right_id = handler.getStereoLeftCameraId(), handler.getStereoRightCameraId()
    K = np.asarray(handler.getCameraIntrinsics(right_id, size[0], size[1]), dtype=np.float64)
    T = np.asarray(handler.getCameraExtrinsics(left_id, right_id, False, dai.LengthUnit.METER),
                   dtype=np.float64)
    baseline_m = float(np.linalg.norm(T[:3, 3]))
    if not baseline_m > 0:
        raise SourceError(f"OAK calibration: baseline between {left_id} and {right_id} is zero "
                          "(device not calibrated?)")
    return _rectified_pair(K, size, baseline_m)


def _rectified_pair(K: np.ndarray, size: tuple[int, int], baseline_m: float) -> StereoCalibration:
    cam = CameraIntrinsics(width=int(size[0]), height=int(size[1]), fx=float(K[0, 0]),
                           fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]))
    T_right_left = np.eye(4)
    T_right_left[0, 3] = -baseline_m
    return StereoCalibration(left=cam, right=cam, T_right_left=T_right_left, rectified=True)


def _gray(frame: Any) -> GrayImage:
    image = np.asarray(frame.getCvFrame())
    if image.ndim == 3:
        image = image[:, :, 0] if image.shape[2] == 1 else image.mean(axis=2).astype(np.uint8)
    return np.ascontiguousarray(image, dtype=np.uint8)


class OakSource(StereoSource):
    """Stereo frames from two depthai message queues (rectified left, rectified right).

    ``pipeline``/``device`` (optional) are stopped/closed by :meth:`close`. ``timeout_s``: no frame
    for that long is :class:`~edge.sources.mynteye.StreamStoppedError`, as is a closed queue.
    ``dropped`` counts the camera frames never yielded, from the gaps in the sequence numbers of
    the pairs yielded: frames the non-blocking host queues discarded when the host was slow, a
    frame whose partner was lost, a frame whose time did not increase. ``rate_hz``: the rate
    the pipeline was asked for (None: unknown).
    """

    def __init__(self, left_queue: Any, right_queue: Any, calibration: StereoCalibration, *,
                 name: str = "OAK", timeout_s: float = 2.0, pipeline: Any = None,
                 device: Any = None, rate_hz: float | None = None) -> None:
        self._queues = (left_queue, right_queue)
        self._calibration = calibration
        self.name = name
        self._timeout = timedelta(seconds=timeout_s)
        self._pipeline, self._device = pipeline, device
        self.frames_read = 0
        self.rate_hz = rate_hz
        self.dropped = 0
        self._closed = False
        self._last_t_ns: int | None = None
        self._last_seq: int | None = None

    @property
    def calibration(self) -> StereoCalibration:
        return self._calibration

    @property
    def rectification(self) -> StereoRectification | None:
        return None

    def _get(self, side: int) -> Any:
        try:
            message = self._queues[side].get(self._timeout)
        except Exception as exc:  # depthai's MessageQueue.QueueException: closed (device gone)
            raise StreamStoppedError(f"{self.name}: stream stopped after {self.frames_read} "
                                     f"frames ({exc})") from exc
        if message is None:
            raise StreamStoppedError(f"{self.name}: no frame for {self._timeout.total_seconds():g}"
                                     f" s after {self.frames_read} frames (device unplugged?)")
        return message

    def _check_transformation(self, frame: Any) -> None:
        """Warn when the frame's own intrinsics disagree with the calibration (> 0.5 %)."""
        transformation = frame.getTransformation()
        if not transformation.isValid():
            return
        K = np.asarray(transformation.getIntrinsicMatrix(), dtype=np.float64)
        expected = self._calibration.left.K
        if not np.allclose(K, expected, rtol=5e-3, atol=0.5):
            logger.warning("%s: frame intrinsics fx=%.2f cx=%.2f cy=%.2f differ from the "
                           "calibration's fx=%.2f cx=%.2f cy=%.2f", self.name, K[0, 0], K[0, 2],
                           K[1, 2], expected[0, 0], expected[0, 2], expected[1, 2])

    def _pair(self) -> tuple[Any, Any]:
        left, right = self._get(0), self._get(1)
        while left.getSequenceNum() != right.getSequenceNum():
            if left.getSequenceNum() < right.getSequenceNum():
                left = self._get(0)
            else:
                right = self._get(1)
        return left, right

    def __iter__(self) -> Iterator[StereoFrame]:
        while not self._closed:
            left, right = self._pair()
            t_ns = timestamp_ns(left.getTimestamp())
            if self._last_t_ns is not None and t_ns <= self._last_t_ns:
                logger.warning("%s: frame %d is not after the previous one; dropped", self.name,
                               left.getSequenceNum())
                continue  # counted in the next pair's sequence gap
            if self._last_t_ns is None:
                self._check_transformation(left)
            self._last_t_ns = t_ns
            seq = int(left.getSequenceNum())
            if self._last_seq is not None and seq > self._last_seq:  # lower: the device restarted
                self.dropped += seq - self._last_seq - 1
            self._last_seq = seq
            left_img, right_img = _gray(left), _gray(right)
            if left_img.shape != (self._calibration.left.height, self._calibration.left.width):
                raise SourceError(f"{self.name}: frame is {left_img.shape[1]}x{left_img.shape[0]},"
                                  f" calibration is for {self._calibration.left.size}")
            yield StereoFrame(index=self.frames_read, t_ns=t_ns, left=left_img, right=right_img)
            self.frames_read += 1

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for owner, method in ((self._pipeline, "stop"), (self._device, "close")):
            if owner is not None:
                try:
                    getattr(owner, method)()
                except RuntimeError as exc:
                    logger.debug("%s: %s() failed on close: %s", self.name, method, exc)



def open_oak(size: tuple[int, int] = DEFAULT_SIZE, fps: float = 30.0,
             device_id: str | None = None) -> OakSource:
    """Connect to an OAK (the first one, or ``device_id``: MX id / IP), start the stereo pipeline.

    Raises :class:`~edge.sources.usb_discovery.CameraNotFoundError` when depthai sees no device,
    :class:`~edge.sources.usb_discovery.CameraPermissionError` when it may not open it.
    """
    dai = _import_dai()
    available = dai.Device.getAllAvailableDevices()
    if not available:
        raise CameraNotFoundError("no OAK camera found (depthai sees no device; USB id 03e7): is "
                                  "it plugged in, and not in use by another program?")
    try:
        device = dai.Device(dai.DeviceInfo(device_id)) if device_id else dai.Device()
        pipeline = dai.Pipeline(device)
        left = pipeline.create(dai.node.Camera).build(dai.CameraBoardSocket.CAM_B)
        right = pipeline.create(dai.node.Camera).build(dai.CameraBoardSocket.CAM_C)
        stereo = pipeline.create(dai.node.StereoDepth).build(
            left.requestOutput(size, fps=fps), right.requestOutput(size, fps=fps))
        stereo.setRectification(True)
        queues = (stereo.rectifiedLeft.createOutputQueue(maxSize=4, blocking=False),
                  stereo.rectifiedRight.createOutputQueue(maxSize=4, blocking=False))
        calibration = rectified_calibration(device.readCalibration(), size)
        pipeline.start()
    except RuntimeError as exc:
        text = str(exc).replace("\n", " ")
        if "permission" in text.lower():
            raise CameraPermissionError(f"OAK camera: permission denied; {UDEV_HINT}") from exc
        raise SourceError(f"OAK camera: cannot start the stereo pipeline: {text}") from exc
    logger.info("OAK %s: rectified %dx%d @ %g Hz, baseline %.4f m, fx %.2f", device.getDeviceId(),
                size[0], size[1], fps, calibration.baseline_m, calibration.left.fx)
    return OakSource(*queues, calibration, name=f"OAK {device.getDeviceId()}",
                     pipeline=pipeline, device=device, rate_hz=fps)
