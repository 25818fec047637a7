"""SIGTERM / SIGINT -> a stop flag the run loop checks between frames.

A signal must not tear a file in half: the first SIGTERM or SIGINT (Ctrl-C) only sets the flag, the
loop finishes the frame it is on, leaves, and the ``with`` / ``finally`` blocks close the
trajectory and the recording, so both are complete and valid; the command then exits 0, which is
what systemd expects from a clean stop. A second signal means "now": it raises
:class:`KeyboardInterrupt`, which still runs the ``finally`` blocks (``edge.cli_util`` turns it
into exit status 130).

Usage::

    with handle_shutdown_signals() as stop:
        for frame in until_stopped(source, stop):
            ...
"""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import TypeVar

logger = logging.getLogger(__name__)

T = TypeVar("T")
DEFAULT_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGTERM, signal.SIGINT)


class StopFlag:
    """Set once a stop was asked for; thread safe; ``reason`` says by what (e.g. ``SIGTERM``)."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.reason: str | None = None

    @property
    def requested(self) -> bool:
        return self._event.is_set()

    def request(self, reason: str) -> None:
        if not self._event.is_set():
            self.reason = reason
            self._event.set()

    def wait(self, timeout_s: float) -> bool:
        """Sleep up to ``timeout_s`` or until a stop is requested; True if it was."""
        return self._event.wait(timeout_s)


@contextmanager
def handle_shutdown_signals(flag: StopFlag | None = None,
                            signals: tuple[signal.Signals, ...] = DEFAULT_SIGNALS,
                            doing: str = "finishing the current frame, then closing files"
                            ) -> Iterator[StopFlag]:
    """Install the two-stage handlers for ``signals`` and restore the previous ones on exit;
    ``doing`` is what the first signal's log line says happens next.

    The handlers replace an *ignored* SIGINT too: a command started in the background by a
    shell script inherits SIGINT ignored, and ``kill -INT`` must still stop it cleanly.
    Must be called from the main thread (a Python rule for signal handlers).
    """
    stop = flag if flag is not None else StopFlag()

    def handler(signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        if stop.requested:
            logger.warning("%s again: stopping now", name)
            raise KeyboardInterrupt(name)
        logger.info("%s: %s (again to force)", name, doing)
        stop.request(name)

    previous = {sig: signal.signal(sig, handler) for sig in signals}
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def until_stopped(items: Iterable[T], stop: StopFlag) -> Iterator[T]:
    """``items`` until ``stop`` is requested (checked before each item is taken and after)."""
    if stop.requested:
        return
    for item in items:
        if stop.requested:
            return
        yield item
        if stop.requested:
            return
