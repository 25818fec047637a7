"""``FrameClock``: per-frame device times -> strictly increasing host-monotonic ``t_ns``.

Cameras stamp frames with their own clock (a V4L2 buffer time, a video file's presentation time);
the runtime wants one clock for everything it logs and publishes: the host's ``time.monotonic_ns``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

logger = logging.getLogger(__name__)


class FrameClock:
    """Turns per-frame device times into strictly increasing host-monotonic ``t_ns``.

    The first frame is anchored at its host arrival time; later frames add the device-time
    difference (exact intervals, no host scheduling jitter). When device times are missing or do
    not increase, the host arrival time is used from then on. With ``check_drift`` (live cameras)
    a device time more than ``max_drift_ns`` away from the host clock re-anchors the mapping.
    """

    def __init__(self, clock_ns: Callable[[], int], check_drift: bool,
                 max_drift_ns: int = 1_000_000_000) -> None:
        self._clock = clock_ns
        self._check_drift = check_drift
        self._max_drift_ns = max_drift_ns
        self._anchor: tuple[int, int] | None = None  # (host ns, device us)
        self._last_device_us: int | None = None
        self._use_host = False
        self.last_t_ns: int | None = None

    def stamp(self, device_ms: float | None) -> int:
        """The ``t_ns`` of a frame that just arrived, whose own time is ``device_ms`` (or None)."""
        host = int(self._clock())
        t_ns = host
        device_us = None if device_ms is None else round(device_ms * 1000.0)
        if not self._use_host and device_us is not None:
            if self._last_device_us is not None and device_us <= self._last_device_us:
                logger.warning("frame timestamps do not increase (%d us after %d us): using the "
                               "host clock", device_us, self._last_device_us)
                self._use_host = True
            else:
                if self._anchor is None:
                    self._anchor = (host, device_us)
                t_ns = self._anchor[0] + (device_us - self._anchor[1]) * 1000
                if self._check_drift and abs(t_ns - host) > self._max_drift_ns:
                    logger.warning("frame clock is %.3f s off the host clock: re-anchoring",
                                   (t_ns - host) / 1e9)
                    self._anchor = (host, device_us)
                    t_ns = host
                self._last_device_us = device_us
        elif device_us is None and self._anchor is not None and not self._use_host:
            logger.warning("frame timestamps stopped: using the host clock")
            self._use_host = True
        if self._use_host:
            t_ns = host
        if self.last_t_ns is not None and t_ns <= self.last_t_ns:
            t_ns = self.last_t_ns + 1
        self.last_t_ns = t_ns
        return t_ns
