"""Replaying past damaged frames: skip them, count them, say so once, and go on.

A recording can hold a frame whose bytes no longer decode (a bad sector, a copy cut short, a
camera glitch written as it came) or, in a EuRoC folder, an image that cannot be read. One such
frame must not end a long replay: :func:`frames_skipping_corrupt` yields every readable frame,
logs the first damaged one as a warning and, when the iteration ends (exhausted, stopped by
``--max-frames`` or interrupted), one line with the count.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from pathlib import Path

from edge.errors import RecordingError
from edge.types import StereoFrame

log = logging.getLogger(__name__)


class SkipCounter:
    """Frames skipped so far: ``count`` and the first one's ``(index, message)``."""

    def __init__(self) -> None:
        self.count = 0
        self.first: tuple[int, str] | None = None


def frames_skipping_corrupt(
    n: int, read: Callable[[int], StereoFrame], where: Path, counter: SkipCounter
) -> Iterator[StereoFrame]:
    """``read(i)`` for ``i < n``; a :class:`RecordingError` skips frame ``i`` and counts it.

    The count is logged once when the iteration ends; ``counter`` keeps it for the caller.
    """
    skipped_here = 0
    try:
        for i in range(n):
            try:
                frame = read(i)
            except RecordingError as exc:
                skipped_here += 1
                counter.count += 1
                if counter.first is None:
                    counter.first = (i, str(exc))
                    log.warning("%s; skipping it (damaged frames are skipped and counted)", exc)
                continue
            yield frame
    finally:
        if skipped_here:
            log.warning("%s: skipped %d damaged frame(s) of %d (first: frame %d)", where,
                        skipped_here, n, counter.first[0] if counter.first else -1)
