"""Unplug and replug: a fake camera disappears and comes back."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from edge.calib.io import StereoRectification
from edge.errors import SourceError
from edge.sources.base import StereoSource
from edge.sources.reconnect import Backoff, ReconnectingSource, SourceEvent
from edge.sources.shutdown import StopFlag
from edge.sources.usb_discovery import CameraNotFoundError
from edge.types import StereoCalibration, StereoFrame
from tests.edge.sources.sbs_video import calibration


class FakeCamera:
    """A camera on a fake clock. ``plan`` lists, per successful open, how many frames it gives
    before it is unplugged (None: then it ends like a file); ``absent`` lists, per outage, how
    many open attempts fail before it is back."""

    def __init__(self, plan: list[int | None], absent: list[int],
                 calib: StereoCalibration | None = None) -> None:
        self.plan, self.absent = list(plan), list(absent)
        self.calib = calib or calibration()
        self.now_ns = 1_000_000_000
        self.opens = 0
        self.failed_opens = 0
        self.recalibrated: StereoCalibration | None = None

    def clock(self) -> int:
        return self.now_ns

    def sleep(self, seconds: float) -> None:
        self.now_ns += int(seconds * 1e9)

    def open(self) -> StereoSource:
        if self.opens > 0 and self.absent and self.absent[0] > 0:
            self.absent[0] -= 1
            self.failed_opens += 1
            raise CameraNotFoundError("no MYNT EYE camera found")
        if self.opens > 0 and self.absent:
            self.absent.pop(0)
        self.opens += 1
        calib = self.recalibrated if (self.recalibrated and self.opens > 1) else self.calib
        return FakeStream(self, self.plan.pop(0), calib)


class FakeStream(StereoSource):
    def __init__(self, camera: FakeCamera, n: int | None, calib: StereoCalibration) -> None:
        self.camera, self.n, self._calib = camera, n, calib
        self.closed = False

    @property
    def calibration(self) -> StereoCalibration:
        return self._calib

    @property
    def rectification(self) -> StereoRectification | None:
        return None

    def __iter__(self) -> Iterator[StereoFrame]:
        img = np.zeros((4, 6), np.uint8)
        for i in range(self.n if self.n is not None else 2):
            self.camera.now_ns += 33_000_000
            yield StereoFrame(index=i, t_ns=self.camera.now_ns, left=img + i, right=img)
        if self.n is not None:
            raise SourceError("/dev/video2: stream stopped after 3 frames")

    def close(self) -> None:
        self.closed = True


def make(camera: FakeCamera, events: list[SourceEvent], **kw: object) -> ReconnectingSource:
    return ReconnectingSource(camera.open, backoff=Backoff(0.5, 2.0, 4.0), on_event=events.append,
                              sleep=camera.sleep, clock_ns=camera.clock, name="MYNT EYE",
                              **kw)  # type: ignore[arg-type]


def test_loss_is_reported_retried_with_backoff_and_the_stream_goes_on() -> None:
    camera = FakeCamera(plan=[3, None], absent=[4])
    events: list[SourceEvent] = []
    with make(camera, events) as source:
        frames = list(source)
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]
    assert [int(f.left[0, 0]) for f in frames] == [0, 1, 2, 0, 1]  # 3 before, 2 after the gap
    t = [f.t_ns for f in frames]
    assert all(b > a for a, b in itertools.pairwise(t))
    assert [e.kind for e in events] == ["lost"] + ["retrying"] * 5 + ["resumed"]
    assert [e.delay_s for e in events if e.kind == "retrying"] == [0.5, 1.0, 2.0, 4.0, 4.0]
    assert camera.failed_opens == 4
    resumed = events[-1]
    assert resumed.attempt == 5 and resumed.frames == 3
    assert resumed.outage_s == pytest.approx(11.5)
    assert "/dev/video2: stream stopped" in events[0].message


def test_gives_up_after_the_outage_limit_with_a_clear_error() -> None:
    camera = FakeCamera(plan=[2], absent=[100])
    events: list[SourceEvent] = []
    source = make(camera, events, max_outage_s=5.0)
    with pytest.raises(SourceError, match=r"did not come back within 5 s \(4 attempts"):
        list(source)
    assert events[-1].kind == "gave_up"


def test_a_different_camera_coming_back_is_an_error() -> None:
    camera = FakeCamera(plan=[1, None], absent=[0])
    base = calibration()
    camera.recalibrated = replace(base, left=replace(base.left, fx=base.left.fx + 5))
    with pytest.raises(SourceError, match="different calibration"):
        list(make(camera, []))


def test_a_stop_during_the_outage_ends_the_stream_quietly() -> None:
    camera = FakeCamera(plan=[2], absent=[100])
    stop = StopFlag()
    events: list[SourceEvent] = []

    def on_event(event: SourceEvent) -> None:
        events.append(event)
        if event.kind == "retrying" and event.attempt == 2:
            stop.request("SIGTERM")

    source = ReconnectingSource(camera.open, on_event=on_event, stop=stop, clock_ns=camera.clock,
                                backoff=Backoff(0.001, 1.0, 0.001))
    assert len(list(source)) == 2
    assert [e.kind for e in events] == ["lost", "retrying", "retrying"]


def test_first_open_failure_is_not_retried() -> None:
    def absent() -> StereoSource:
        raise CameraNotFoundError("no MYNT EYE camera found")

    with pytest.raises(CameraNotFoundError):
        ReconnectingSource(absent)
