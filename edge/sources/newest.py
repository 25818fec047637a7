"""``NewestFrames``: a live camera read in its own thread; the front end gets the newest frame.

A camera delivers at its own rate (30 Hz) whatever the runtime does. When the front end is slower,
the frames wait in the driver (V4L2's buffers, depthai's host queue): pulled one by one, each is
older than the last, and once those buffers are full the driver drops frames without telling
anyone. Here a reader thread takes every frame off the camera as it arrives and keeps only the
newest in a single slot; the consumer takes that one. A frame replaced before it was taken is
*dropped* and counted (:attr:`NewestFrames.skipped`), and so are the frames the camera itself says
it lost (``dropped`` of the wrapped source, when it has one: the OAK's sequence-number gaps). So:

* latency stays bounded: the frame processed is the newest one, never a stale queued one;
* nothing queues: at most one frame waits;
* the count is exact: once the stream is over, ``produced == delivered + skipped``.

An error of the camera (a lost stream, :class:`~edge.errors.SourceError`) reaches the consumer
after the frame read before it, so :class:`~edge.sources.reconnect.ReconnectingSource` outside
still sees it and reopens. Closing stops the thread and waits for it (a camera read returns
within its timeout), then closes the camera.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator

from edge.calib.io import StereoRectification
from edge.sources.base import StereoSource
from edge.types import StereoCalibration, StereoFrame

log = logging.getLogger(__name__)

#: Seconds :meth:`NewestFrames.close` waits for the reader thread (a camera read times out
#: after 2 s).
_JOIN_S = 5.0


class NewestFrames(StereoSource):
    """``source``'s frames, read in a thread, the newest handed out (see the module docstring).

    ``produced``: frames read off the camera; ``delivered``: frames handed to the consumer;
    ``skipped``: frames replaced (or left at the end) before the consumer took them.
    """

    def __init__(self, source: StereoSource, name: str = "camera") -> None:
        self._source = source
        self.name = name
        self.rate_hz: float | None = getattr(source, "rate_hz", None)
        self._cond = threading.Condition()
        self._slot: StereoFrame | None = None
        self._error: BaseException | None = None
        self._ended = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False
        self.produced = 0
        self.delivered = 0
        self.skipped = 0

    @property
    def calibration(self) -> StereoCalibration:
        return self._source.calibration

    @property
    def rectification(self) -> StereoRectification | None:
        return self._source.rectification

    @property
    def dropped(self) -> int:
        """Camera frames that were never processed: replaced here, or lost by the camera."""
        return self.skipped + int(getattr(self._source, "dropped", 0))

    @property
    def waiting(self) -> int:
        """Frames read and not yet taken: 0 or 1."""
        with self._cond:
            return int(self._slot is not None)

    def _read(self) -> None:
        frames = iter(self._source)
        try:
            for frame in frames:
                with self._cond:
                    if self._slot is not None:
                        self.skipped += 1
                    self._slot = frame
                    self.produced += 1
                    self._cond.notify_all()
                if self._stop.is_set():
                    return
        except BaseException as exc:  # handed to the consumer, raised there
            with self._cond:
                self._error = exc
                self._ended = True  # raised once; iterating again just ends
                self._cond.notify_all()
            return
        finally:
            close = getattr(frames, "close", None)
            if close is not None:
                close()
        with self._cond:
            self._ended = True
            self._cond.notify_all()

    def __iter__(self) -> Iterator[StereoFrame]:
        """Start reading the camera (at once, not at the first ``next``); the newest frames."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._read, name=f"{self.name}-reader",
                                            daemon=True)
            self._thread.start()
        return self._newest()

    def _newest(self) -> Iterator[StereoFrame]:
        while True:
            with self._cond:
                while (self._slot is None and self._error is None and not self._ended
                       and not self._stop.is_set()):
                    self._cond.wait(0.5)
                frame, self._slot = self._slot, None
                if frame is None:
                    if self._error is not None:
                        error, self._error = self._error, None
                        raise error
                    return
                self.delivered += 1
            yield frame

    def close(self) -> None:
        """Stop the reader thread, count a frame left untaken, close the camera (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(_JOIN_S)
            if self._thread.is_alive():
                log.warning("%s: reader thread still in a camera read after %.0f s; the "
                            "camera is left open", self.name, _JOIN_S)
                return
        with self._cond:
            if self._slot is not None:
                self.skipped += 1
                self._slot = None
        self._source.close()
