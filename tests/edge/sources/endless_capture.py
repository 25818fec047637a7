"""A capture that plays side-by-side test frames forever at a nominal rate (a camera stand-in)."""

from __future__ import annotations

import time
from typing import Any

import cv2

from tests.edge.sources.sbs_video import sbs_frame

PERIOD = 8  # distinct frames before the content repeats


class EndlessCapture:
    """``read()`` gives ``sbs_frame(i % PERIOD)`` every ``period_s`` (real sleeping)."""

    def __init__(self, fps: float = 100.0, period_s: float | None = None) -> None:
        self.fps = fps
        self.period_s = 1.0 / fps if period_s is None else period_s
        self.i = -1

    def read(self) -> tuple[bool, Any]:
        time.sleep(self.period_s)
        self.i += 1
        return True, sbs_frame(self.i % PERIOD)

    def get(self, prop: int) -> float:
        assert prop == cv2.CAP_PROP_POS_MSEC
        return self.i * 1000.0 / self.fps

    def release(self) -> None:
        return None
