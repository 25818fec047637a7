"""The trainer's view of a recording: rectified left images, nothing else.

The trainer learns from the SLAM's outliers only, so this view exposes no ground truth: the
recording's masks and poses are dropped as frames are read (bench/trainer_eval.py reads them, to
measure the trainer, through its own reader).
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from edge.calib.rectify import Rectifier
from edge.sources.replay import ReplaySource, open_replay

U8 = NDArray[np.uint8]


class LeftImages:
    """Random access to the rectified left images of a recording (a small LRU cache)."""

    def __init__(self, recording: Path, cache: int = 48) -> None:
        self.path = Path(recording)
        self._src: ReplaySource = open_replay(self.path)
        self._rect = Rectifier(self._src.calibration, self._src.rectification)
        self.rate_hz = float(getattr(self._src, "rate_hz", None) or 20.0)
        self.width, self.height = self._rect.camera.width, self._rect.camera.height
        self._cache: OrderedDict[int, U8] = OrderedDict()
        self._cap = cache

    def __len__(self) -> int:
        return len(self._src)

    def __getitem__(self, i: int) -> U8:
        hit = self._cache.get(i)
        if hit is not None:
            self._cache.move_to_end(i)
            return hit
        f = self._src[i]
        left, _ = self._rect.rectify_images(f.left, f.right)
        img = np.ascontiguousarray(left, np.uint8)
        self._cache[i] = img
        if len(self._cache) > self._cap:
            self._cache.popitem(last=False)
        return img

    def close(self) -> None:
        self._src.close()

    def __enter__(self) -> LeftImages:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
