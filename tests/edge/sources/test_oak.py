"""OakSource without a device: host-built dai.ImgFrame objects through dai.Pipeline(False)."""

from __future__ import annotations

import logging
from datetime import timedelta

import depthai as dai  # the camera extra; required, not skipped
import numpy as np
import pytest

from edge.sources.mynteye import StreamStoppedError
from edge.sources.oak import OakSource, open_oak, rectified_calibration, timestamp_ns
from edge.sources.usb_discovery import CameraNotFoundError

W, H = 64, 40
T0_US = 12_000_123  # first frame at 12.000123 s on the steady clock


def image(seq: int, side: int) -> np.ndarray:
    img = np.full((H, W), 10 * seq + side, np.uint8)
    img[0, :4] = side * 255  # tells left (0) from right (255)
    return img


def img_frame(seq: int, side: int) -> dai.ImgFrame:
    frame = dai.ImgFrame()
    frame.setCvFrame(image(seq, side), dai.ImgFrame.Type.GRAY8)
    frame.setSequenceNum(seq)
    frame.setTimestamp(timedelta(microseconds=T0_US + seq * 33_333))
    return frame


class StereoPlayer(dai.node.ThreadedHostNode):
    """A host node standing in for StereoDepth: sends rectified left/right frames.

    Right frame 2 is missing (dropped on the link), so left 2 has no partner."""

    def __init__(self) -> None:
        super().__init__()
        self.left = self.createOutput()
        self.right = self.createOutput()

    def run(self) -> None:
        for seq in range(5):
            self.left.send(img_frame(seq, 0))
            if seq != 2:
                self.right.send(img_frame(seq, 1))


def handler() -> dai.CalibrationHandler:
    """An OAK-D-like calibration: 1280x800 sockets B (left) and C (right), 7.5 cm baseline."""
    calib = dai.CalibrationHandler()
    calib.setCameraIntrinsics(dai.CameraBoardSocket.CAM_B, [[801.0, 0, 639.0], [0, 801.0, 401.0],
                                                           [0, 0, 1]], dai.Size2f(1280, 800))
    calib.setCameraIntrinsics(dai.CameraBoardSocket.CAM_C, [[800.0, 0, 642.0], [0, 800.0, 398.0],
                                                           [0, 0, 1]], dai.Size2f(1280, 800))
    for socket in (dai.CameraBoardSocket.CAM_B, dai.CameraBoardSocket.CAM_C):
        calib.setDistortionCoefficients(socket, [0.1, -0.05] + [0.0] * 12)
    calib.setCameraExtrinsics(dai.CameraBoardSocket.CAM_B, dai.CameraBoardSocket.CAM_C,
                              np.eye(3).tolist(), [-7.5, 0.0, 0.0], [-7.5, 0.0, 0.0])
    calib.setStereoLeft(dai.CameraBoardSocket.CAM_B, np.eye(3).tolist())
    calib.setStereoRight(dai.CameraBoardSocket.CAM_C, np.eye(3).tolist())
    return calib


def test_rectified_calibration_from_the_device_handler() -> None:
    calib = rectified_calibration(handler(), (640, 400))
    assert calib.rectified
    assert calib.left == calib.right
    # the right camera's intrinsics, scaled from 1280x800 to 640x400
    assert (calib.left.fx, calib.left.fy, calib.left.cx, calib.left.cy) == (400.0, 400.0,
                                                                            321.0, 199.0)
    assert calib.left.distortion == (0.0, 0.0, 0.0, 0.0, 0.0)
    assert calib.baseline_m == pytest.approx(0.075, abs=1e-7)
    assert calib.T_right_left[0, 3] == pytest.approx(-0.075, abs=1e-7)


def test_host_pipeline_frames_are_paired_by_sequence_and_stamped() -> None:
    pipeline = dai.Pipeline(False)
    player = pipeline.create(StereoPlayer)
    left_q = player.left.createOutputQueue()
    right_q = player.right.createOutputQueue()
    pipeline.start()
    calib = rectified_calibration(handler(), (W, H))
    source = OakSource(left_q, right_q, calib, timeout_s=0.3, pipeline=pipeline)
    frames = []
    with pytest.raises(StreamStoppedError, match=r"no frame for 0\.3 s after 4 frames"):
        for frame in source:
            frames.append(frame)
    source.close()
    assert [f.index for f in frames] == [0, 1, 2, 3]
    seqs = [0, 1, 3, 4]
    assert [f.t_ns for f in frames] == [(T0_US + s * 33_333) * 1000 for s in seqs]
    for f, seq in zip(frames, seqs, strict=True):
        np.testing.assert_array_equal(f.left, image(seq, 0))
        np.testing.assert_array_equal(f.right, image(seq, 1))
    assert source.dropped == 1


def test_closed_queue_is_a_stopped_stream() -> None:
    left_q, right_q = dai.MessageQueue("left", 4, False), dai.MessageQueue("right", 4, False)
    left_q.send(img_frame(0, 0))
    right_q.send(img_frame(0, 1))
    source = OakSource(left_q, right_q, rectified_calibration(handler(), (W, H)), name="OAK x")
    stream = iter(source)
    assert next(stream).index == 0
    left_q.close()
    with pytest.raises(StreamStoppedError, match="OAK x: stream stopped after 1 frames"):
        next(stream)


def test_frame_intrinsics_that_disagree_are_reported(caplog: pytest.LogCaptureFixture) -> None:
    left_q, right_q = dai.MessageQueue("left", 4, False), dai.MessageQueue("right", 4, False)
    left = img_frame(0, 0)
    transformation = dai.ImgTransformation(W, H, [[50.0, 0, 32.0], [0, 50.0, 20.0], [0, 0, 1]])
    left.setTransformation(transformation)
    left_q.send(left)
    right_q.send(img_frame(0, 1))
    source = OakSource(left_q, right_q, rectified_calibration(handler(), (W, H)))
    with caplog.at_level(logging.WARNING, logger="edge.sources.oak"):
        next(iter(source))
    assert "differ from the calibration" in caplog.text


def test_timestamp_conversion_is_exact() -> None:
    assert timestamp_ns(timedelta(days=1, seconds=2, microseconds=3)) == 86_402_000_003_000


def test_no_device_is_one_clear_line() -> None:
    with pytest.raises(CameraNotFoundError) as err:
        open_oak()
    assert "no OAK camera found" in str(err.value) and "\n" not in str(err.value)
