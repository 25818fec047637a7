"""``ReconnectingSource``: a camera that is unplugged and plugged back keeps the run going.

It wraps a function that opens a live source. When the stream fails with a
:class:`~edge.errors.SourceError` (unplugged, USB reset), it reports the loss, retries the open with
exponential backoff, and when the camera is back it reports that and goes on yielding frames:
``index`` keeps counting and ``t_ns`` keeps increasing, so the runtime sees one stream with a gap.
Every change is a :class:`SourceEvent` given to ``on_event`` *before* the next frame, so the
runtime can publish its state (``edge.status/1``) and, on ``resumed``, relocalise or start a new
map. A camera that comes back with a different calibration (another unit) is an error, and so is
an outage longer than ``max_outage_s``.

The first open is not retried: a camera that is not there at start is a clear error at once
(systemd's restart policy covers a device that boots before its camera).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Literal

import numpy as np

from edge.calib.io import StereoRectification
from edge.errors import SourceError
from edge.sources.base import StereoSource
from edge.sources.shutdown import StopFlag
from edge.types import CameraIntrinsics, StereoCalibration, StereoFrame

logger = logging.getLogger(__name__)

EventKind = Literal["lost", "retrying", "resumed", "gave_up"]


@dataclass(frozen=True)
class SourceEvent:
    """Something that happened to the stream.

    ``t_ns``: host monotonic time of the event; ``attempt``: reopen attempt (1-based; 0 for
    ``lost``); ``frames``: frames delivered so far; ``delay_s``: wait before this attempt
    (``retrying``); ``outage_s``: how long the camera was gone (``resumed``, ``gave_up``).
    """

    kind: EventKind
    t_ns: int
    message: str
    attempt: int = 0
    frames: int = 0
    delay_s: float | None = None
    outage_s: float | None = None


@dataclass(frozen=True)
class Backoff:
    """Wait before reopen attempt ``n`` (1-based): ``initial_s * factor**(n-1)``, <= ``max_s``."""

    initial_s: float = 0.5
    factor: float = 2.0
    max_s: float = 10.0

    def delay_s(self, attempt: int) -> float:
        return float(min(self.max_s, self.initial_s * self.factor ** max(0, attempt - 1)))


def _same_camera(a: CameraIntrinsics, b: CameraIntrinsics) -> bool:
    return (a.size == b.size and np.allclose([a.fx, a.fy, a.cx, a.cy], [b.fx, b.fy, b.cx, b.cy])
            and np.allclose(a.distortion, b.distortion))


def same_calibration(a: StereoCalibration, b: StereoCalibration) -> bool:
    """True when two calibrations describe the same pair (to float tolerance)."""
    return (a.rectified == b.rectified and _same_camera(a.left, b.left)
            and _same_camera(a.right, b.right) and np.allclose(a.T_right_left, b.T_right_left))


class ReconnectingSource(StereoSource):
    """A live source that survives unplug/replug; see the module docstring.

    ``open_source`` opens the camera (raising :class:`~edge.errors.SourceError` while it is
    absent). ``stop`` ends the wait between attempts early (Ctrl-C / SIGTERM during an outage).
    ``sleep`` and ``clock_ns`` are injectable for tests.
    """

    def __init__(self, open_source: Callable[[], StereoSource], *, backoff: Backoff | None = None,
                 max_outage_s: float | None = None,
                 on_event: Callable[[SourceEvent], None] | None = None,
                 stop: StopFlag | None = None, sleep: Callable[[float], None] = time.sleep,
                 clock_ns: Callable[[], int] = time.monotonic_ns, name: str = "camera") -> None:
        self._open = open_source
        self._backoff = backoff or Backoff()
        self._max_outage_s = max_outage_s
        self._on_event = on_event
        self._stop = stop
        self._sleep = sleep
        self._clock = clock_ns
        self.name = name
        self._current: StereoSource | None = open_source()
        self._calibration = self._current.calibration
        self._rectification = self._current.rectification
        self.rate_hz: float | None = getattr(self._current, "rate_hz", None)
        self._dropped_before = 0  # camera frames dropped by the sources closed so far
        self.frames = 0
        self.outages = 0
        self._last_t_ns: int | None = None

    @property
    def calibration(self) -> StereoCalibration:
        return self._calibration

    @property
    def rectification(self) -> StereoRectification | None:
        return self._rectification

    @property
    def dropped(self) -> int:
        """Camera frames never processed (their ``dropped``), over every reconnection."""
        current = 0 if self._current is None else int(getattr(self._current, "dropped", 0))
        return self._dropped_before + current

    def _emit(self, kind: EventKind, message: str, attempt: int = 0,
              delay_s: float | None = None, outage_s: float | None = None) -> None:
        event = SourceEvent(kind, int(self._clock()), message, attempt=attempt,
                            frames=self.frames, delay_s=delay_s, outage_s=outage_s)
        log = logger.warning if kind in ("lost", "gave_up") else logger.info
        log("%s", message)
        if self._on_event is not None:
            self._on_event(event)

    def _wait(self, seconds: float) -> bool:
        """Wait; False if a stop was requested meanwhile."""
        if self._stop is not None:
            return not self._stop.wait(seconds)
        self._sleep(seconds)
        return True

    def _reopen(self, reason: str) -> StereoSource | None:
        """Retry until the camera is back (its source), a stop (None), or the outage limit."""
        lost_at = self._clock()
        self.outages += 1
        self._emit("lost", f"{self.name}: lost ({reason}); retrying")
        attempt = 0
        while True:
            attempt += 1
            delay = self._backoff.delay_s(attempt)
            self._emit("retrying", f"{self.name}: reopen attempt {attempt} in {delay:.1f} s",
                       attempt=attempt, delay_s=delay)
            if not self._wait(delay):
                return None
            outage_s = (self._clock() - lost_at) / 1e9
            try:
                source = self._open()
            except SourceError as exc:
                logger.debug("%s: attempt %d failed: %s", self.name, attempt, exc)
                if self._max_outage_s is not None and outage_s >= self._max_outage_s:
                    message = (f"{self.name}: did not come back within {self._max_outage_s:g} s "
                               f"({attempt} attempts; last: {exc})")
                    self._emit("gave_up", message, attempt=attempt, outage_s=outage_s)
                    raise SourceError(message) from exc
                continue
            if not same_calibration(source.calibration, self._calibration):
                source.close()
                raise SourceError(f"{self.name}: the camera that came back has a different "
                                  "calibration (another unit?); restart to use it")
            self._emit("resumed", f"{self.name}: back after {outage_s:.1f} s "
                       f"({attempt} attempts)", attempt=attempt, outage_s=outage_s)
            return source

    def __iter__(self) -> Iterator[StereoFrame]:
        while self._current is not None:
            try:
                for frame in self._current:
                    if self._last_t_ns is not None and frame.t_ns <= self._last_t_ns:
                        logger.warning("%s: dropping a frame whose time %d is not after %d",
                                       self.name, frame.t_ns, self._last_t_ns)
                        continue
                    self._last_t_ns = frame.t_ns
                    out = frame if frame.index == self.frames else dataclasses.replace(
                        frame, index=self.frames)
                    self.frames += 1
                    yield out
                    if self._stop is not None and self._stop.requested:
                        return
            except SourceError as exc:
                self._current.close()
                self._dropped_before += int(getattr(self._current, "dropped", 0))
                self._current = None
                self._current = self._reopen(str(exc))
                continue
            return  # the source ended by itself (a file): so does the stream

    def close(self) -> None:
        if self._current is not None:
            self._current.close()
            self._dropped_before += int(getattr(self._current, "dropped", 0))
            self._current = None

