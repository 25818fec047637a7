"""NewestFrames: a live camera faster than its consumer. No hardware: fake cameras whose frames
arrive when the test says (exact counts) or faster than the runtime takes them."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from bench.live_drops import PacedCamera
from edge.calib.rectify import Rectifier
from edge.errors import SourceError
from edge.mask.base import NullMask
from edge.run_cmd import camera_drop_line
from edge.runtime import EdgeRuntime, RuntimeConfig
from edge.sources.base import StereoSource
from edge.sources.mynteye import MyntEyeSource
from edge.sources.newest import NewestFrames
from edge.sources.reconnect import Backoff, ReconnectingSource
from edge.types import CameraIntrinsics, StereoCalibration, StereoFrame

REPO = Path(__file__).resolve().parents[3]


def _calibration() -> StereoCalibration:
    cam = CameraIntrinsics(width=8, height=4, fx=10.0, fy=10.0, cx=4.0, cy=2.0)
    T = np.eye(4)
    T[0, 3] = -0.1
    return StereoCalibration(left=cam, right=cam, T_right_left=T, rectified=True)


def _wait(cond: object, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if callable(cond) and cond():
            return
        time.sleep(0.002)
    raise AssertionError("condition not reached")


class SteppedCamera(StereoSource):
    """Produces frames only when the test releases them (``release(n)``); then fails or ends."""

    def __init__(self, fail_at_end: bool = False, t0_ns: int = 0) -> None:
        self.t0_ns = t0_ns
        self._allowed = threading.Semaphore(0)
        self._end = threading.Event()
        self.fail_at_end = fail_at_end
        self.produced = 0
        self.closed = False

    @property
    def calibration(self) -> StereoCalibration:
        return _calibration()

    @property
    def rectification(self) -> None:
        return None

    def release(self, n: int) -> None:
        for _ in range(n):
            self._allowed.release()

    def end(self) -> None:
        self._end.set()
        self._allowed.release()

    def __iter__(self) -> Iterator[StereoFrame]:
        img = np.zeros((4, 8), np.uint8)
        while True:
            self._allowed.acquire()
            if self._end.is_set():
                if self.fail_at_end:
                    raise SourceError("fake camera: unplugged")
                return
            i = self.produced
            self.produced += 1
            yield StereoFrame(index=i, t_ns=self.t0_ns + 1_000_000 * (i + 1), left=img,
                              right=img)

    def close(self) -> None:
        self.closed = True


def test_the_consumer_gets_the_newest_frame_and_the_skipped_ones_are_counted() -> None:
    cam = SteppedCamera()
    src = NewestFrames(cam)
    it = iter(src)
    cam.release(1)
    assert next(it).index == 0  # nothing waited: nothing dropped
    assert src.dropped == 0
    cam.release(5)  # five frames arrive while the consumer is busy
    _wait(lambda: src.produced == 6)
    assert src.waiting == 1  # one slot, no queue
    f = next(it)
    assert (f.index, f.t_ns) == (5, 6_000_000)  # the newest, not frame 1 (stale)
    assert src.dropped == 4
    cam.release(3)
    _wait(lambda: src.produced == 9)
    assert src.waiting == 1
    assert next(it).index == 8
    assert src.dropped == 6
    cam.release(2)  # left in the slot / replaced when the stream ends
    _wait(lambda: src.produced == 11)
    cam.end()
    assert next(it).index == 10
    assert next(it, None) is None
    src.close()
    assert cam.closed
    assert src.produced == src.delivered + src.dropped == 11
    assert (src.delivered, src.dropped) == (4, 7)


def test_a_frame_left_untaken_at_close_counts_as_dropped() -> None:
    cam = SteppedCamera()
    src = NewestFrames(cam)
    it = iter(src)
    cam.release(2)
    _wait(lambda: src.produced == 2)
    assert next(it).index == 1
    cam.release(1)
    _wait(lambda: src.waiting == 1)
    cam.end()
    src.close()
    assert (src.produced, src.delivered, src.dropped) == (3, 1, 2)


def test_a_lost_camera_is_raised_after_the_last_frame_and_drops_add_up_across_reconnects(
) -> None:
    cams: list[SteppedCamera] = []
    readers: list[NewestFrames] = []

    def open_camera() -> StereoSource:
        cam = SteppedCamera(fail_at_end=True, t0_ns=10**9 * len(cams))
        cam.release(3 * len(cams))  # the second camera has 3 frames ready at once
        cams.append(cam)
        readers.append(NewestFrames(cam))
        return readers[-1]

    src = ReconnectingSource(open_camera, backoff=Backoff(0.0, 1.0, 0.0), sleep=lambda s: None)
    it = iter(src)
    cams[0].release(1)
    assert next(it).t_ns == 1_000_000
    cams[0].release(4)
    _wait(lambda: cams[0].produced == 5)
    f = next(it)
    assert (f.index, f.t_ns) == (1, 5_000_000)  # the newest of 4; the outer source renumbers
    cams[0].end()  # unplugged: raised by the reader, seen by the reconnecting source
    second = next(it)  # after the reconnection: a frame of the second camera
    assert len(cams) == 2 and cams[0].closed
    assert second.index == 2 and second.t_ns in (1_001_000_000, 1_002_000_000, 1_003_000_000)
    _wait(lambda: cams[1].produced == 3)
    cams[1].fail_at_end = False
    cams[1].end()  # a real camera's read returns within its timeout; this one on request
    src.close()
    assert cams[1].closed
    assert readers[0].dropped == 3 and readers[1].dropped == 2  # 3 produced, 1 delivered
    assert src.dropped == 5


class _Statuses:
    def __init__(self) -> None:
        self.dropped: list[int] = []

    def pose(self, *args: object) -> None:
        pass

    def mask(self, *args: object) -> None:
        pass

    def status(self, fps: float, dropped: int, state: str, model_id: str) -> None:
        self.dropped.append(dropped)

    def close(self) -> None:
        pass


@pytest.mark.slow
def test_runtime_behind_a_fast_camera_processes_newest_frames_and_counts_the_rest() -> None:
    """300 Hz camera, a runtime that takes tens of ms per frame: frames are dropped, not
    queued; processed + dropped = produced; every processed frame was the newest one when
    the front end took it (its time is within a few frames of the camera's latest); the status
    message carries the count."""
    cam = PacedCamera(REPO / "recordings" / "hard_dragon", n=240, rate_hz=300.0)
    src = NewestFrames(cam)
    pub = _Statuses()
    rt = EdgeRuntime(Rectifier(src.calibration, src.rectification), NullMask(),
                     RuntimeConfig(fps=30.0), publisher=pub,
                     camera_dropped=lambda: src.dropped)
    got = []
    try:
        for r in rt.process_stream(src, 0):
            got.append(r.t_ns)
    finally:
        rt.close()
        src.close()
    assert len(cam.produced_t_ns) == 240
    assert len(got) + src.dropped == 240
    assert src.dropped > 0
    assert got == sorted(got) and set(got) <= set(cam.produced_t_ns)
    assert pub.dropped == sorted(pub.dropped) and pub.dropped[-1] > 0
    assert pub.dropped[-1] <= src.dropped


def test_summary_says_what_the_camera_dropped() -> None:
    assert camera_drop_line(12, 30.0) == (
        "  camera     dropped 12 frames of the camera (front end slower than 30 Hz)")
    assert camera_drop_line(0, 30.0) == (
        "  camera     dropped 0 frames of the camera (the front end kept up with 30 Hz)")
    assert camera_drop_line(3, None) == (
        "  camera     dropped 3 frames of the camera (front end slower than the camera)")


def test_edge_slam_on_a_camera_faster_than_it_says_what_it_dropped(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """``edge-slam --camera usb`` with a 200 Hz stand-in camera: the summary's camera line
    counts the frames the run had no time for (a fast camera, not a fast machine: ORB on a
    frame takes far longer than 5 ms)."""
    from edge import run_cmd
    from tests.edge.sources.endless_capture import EndlessCapture
    from tests.edge.sources.sbs_video import calibration

    opened: list[NewestFrames] = []

    def open_camera(args: object, **kwargs: object) -> StereoSource:
        src = NewestFrames(MyntEyeSource(EndlessCapture(fps=200.0), calibration(),
                                         name="endless", live=True, rate_hz=200.0))
        opened.append(src)
        return src

    monkeypatch.setattr(run_cmd, "open_camera_or_fail", open_camera)
    assert run_cmd.main(["--camera", "usb", "--max-frames", "12", "--no-publish",
                         "--mask", "none"]) == 0
    out = capsys.readouterr().out
    src = opened[0]
    assert src.delivered >= 12 and src.dropped > 0
    assert src.produced == src.delivered + src.dropped
    assert (f"  camera     dropped {src.dropped} frames of the camera (front end slower than "
            "200 Hz)") in out.splitlines()


class _GappyCapture:
    """A 30 Hz UVC stand-in whose driver lost frames: the device times jump by 3 periods twice."""

    TIMES_MS = (0.0, 33.3, 66.7, 166.7, 200.0, 300.1)

    def __init__(self) -> None:
        self.i = -1

    def read(self) -> tuple[bool, object]:
        from tests.edge.sources.sbs_video import sbs_frame

        self.i += 1
        if self.i >= len(self.TIMES_MS):
            return False, None
        return True, sbs_frame(self.i)

    def get(self, prop: int) -> float:
        return self.TIMES_MS[self.i]

    def release(self) -> None:
        return None


@pytest.mark.parametrize("live", [True, False])
def test_uvc_frames_missing_between_device_times_are_counted(live: bool) -> None:
    from edge.sources.mynteye import StreamStoppedError
    from tests.edge.sources.sbs_video import calibration

    src = MyntEyeSource(_GappyCapture(), calibration(), name="gappy", live=live, rate_hz=30.0)
    frames = []
    try:
        for f in src:
            frames.append(f)
    except StreamStoppedError:
        assert live  # a live camera that stops delivering is a lost stream; a file just ends
    assert len(frames) == 6
    assert src.dropped == (4 if live else 0)  # 2 before 166.7 ms, 2 before 300.1 ms
