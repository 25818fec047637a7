"""Recognising frames whose image carries no information: black, saturated, or frozen.

A covered lens gives black frames, a camera pointed at a lamp or still adjusting its exposure
gives saturated ones, and a stalled driver or a dropped stream repeats the last buffer: the
same bytes again. None of them says anything about where the camera is, so the runtime does not
feed them to tracking or relocalisation; it counts them and reports them in the summary.

The test looks at the left image (the one tracking uses), subsampled every ``stride`` pixels in
both directions: *black* when fewer than ``1 - fraction`` of the samples are brighter than
``dark_level``, *saturated* when fewer than that are darker than ``bright_level``; *frozen* when
the left image (and the right one, in stereo) is byte for byte the previous frame's. A dim but
textured image is neither black nor saturated; sensor noise alone makes consecutive real frames
differ, so only a repeated buffer is frozen (a noise-free rendering of a still camera is too).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from edge.types import GrayImage, StereoFrame

#: Why a frame carries no information.
BlindKind = Literal["black", "saturated", "frozen"]
BLIND_KINDS: tuple[BlindKind, ...] = ("black", "saturated", "frozen")


@dataclass(frozen=True)
class ImageCheckConfig:
    """Thresholds of :class:`ImageCheck` (8-bit grey levels)."""

    dark_level: int = 20
    bright_level: int = 235
    #: Share of the samples that must be dark (bright) for a black (saturated) image.
    fraction: float = 0.99
    stride: int = 4


class ImageCheck:
    """Classifies each frame of a stream in order; it remembers the previous frame's images.

    ``check(frame)`` returns ``None`` for a frame worth tracking, else its :data:`BlindKind`.
    Black and saturated come before frozen (a run of black frames is black). Costs well under a
    millisecond per 752x480 pair (one compare, one copy, two counts on 1/16 of the pixels).
    """

    def __init__(self, config: ImageCheckConfig | None = None, *, stereo: bool = True) -> None:
        self.config = config or ImageCheckConfig()
        self.stereo = stereo
        self._prev_left: GrayImage | None = None
        self._prev_right: GrayImage | None = None

    def check(self, frame: StereoFrame) -> BlindKind | None:
        """The kind of information-free image ``frame`` is, or ``None`` (uint8 images)."""
        left = np.asarray(frame.left)
        right = np.asarray(frame.right) if self.stereo else None
        frozen = (
            self._prev_left is not None
            and np.array_equal(left, self._prev_left)
            and (right is None or self._prev_right is None or np.array_equal(right,
                                                                             self._prev_right))
        )
        # copies: a driver may hand out the same buffer again with new contents
        self._prev_left = left.copy()
        self._prev_right = None if right is None else right.copy()
        exposure = self.exposure(left)
        if exposure is not None:
            return exposure
        return "frozen" if frozen else None

    def exposure(self, image: GrayImage) -> BlindKind | None:
        """``"black"``, ``"saturated"`` or ``None`` for one 8-bit grey image ``(h, w)``."""
        c = self.config
        sample = image[:: c.stride, :: c.stride]
        allowed = (1.0 - c.fraction) * sample.size
        if np.count_nonzero(sample > c.dark_level) < allowed:
            return "black"
        if np.count_nonzero(sample < c.bright_level) < allowed:
            return "saturated"
        return None
