"""``prefetched(items, depth)``: iterate while a reader thread stays up to ``depth`` items ahead.

Reading a recorded frame is mostly decoding (PNG, JPEG), which OpenCV does without the GIL: in
its own thread it overlaps the front end and tracking instead of adding to them. The queue is
bounded (``depth`` items), so a slow consumer holds the reader back instead of filling memory.
Exceptions raised by ``items`` reach the consumer at the position where they happened.
Closing the iterator (``close()``, the end of a ``for`` loop, garbage collection) stops the
thread and waits for it, so the source can be closed safely afterwards.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Generator, Iterable
from typing import TypeVar

log = logging.getLogger(__name__)

T = TypeVar("T")

#: Seconds between checks of the stop flag while the queue is full.
_POLL_S = 0.05
#: Seconds to wait for the reader thread when the consumer stops early.
_JOIN_S = 5.0


def prefetched(items: Iterable[T], depth: int = 2, name: str = "prefetch") -> Generator[T]:
    """The items of ``items`` in order, read up to ``depth`` ahead in a thread named ``name``.

    ``depth`` must be at least 1. The thread is a daemon: a source blocked for good (a camera
    that stopped answering) cannot keep the process alive.
    """
    if depth < 1:
        raise ValueError(f"prefetch depth must be at least 1, got {depth}")
    box: queue.Queue[tuple[str, object]] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(kind: str, value: object) -> bool:
        while not stop.is_set():
            try:
                box.put((kind, value), timeout=_POLL_S)
                return True
            except queue.Full:
                continue
        return False

    def read() -> None:
        try:
            for item in items:
                if not put("item", item):
                    return
            put("end", None)
        except BaseException as exc:  # handed to the consumer, raised there
            put("error", exc)

    thread = threading.Thread(target=read, name=name, daemon=True)
    thread.start()
    try:
        while True:
            kind, value = box.get()
            if kind == "end":
                return
            if kind == "error":
                assert isinstance(value, BaseException)
                raise value
            yield value  # type: ignore[misc]
    finally:
        stop.set()
        thread.join(_JOIN_S)
        if thread.is_alive():
            log.warning("%s: reader thread still busy after %.0f s; left behind", name, _JOIN_S)
