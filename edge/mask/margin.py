"""``--mask-margin PX``: a provider's masks grown by a margin before keypoints are dropped.

A keypoint is a corner: one on the object's outline is formed by the object and the background
together, and its descriptor (a 31 px patch) sees both, so it moves with the object. A network's
mask also tends to stop a few pixels inside the outline. Growing the mask by a margin drops those
keypoints too (measured in BENCHMARKS.md, "the mask margin"); the static background loses only
the keypoints next to the object.

The margin is given in pixels at 1280 px wide and scaled with the image width. A network's
default depends on the SLAM: 20 px for stereo, none for monocular (see the constants below).
The grown mask is the one the SLAM uses, so it is also what ``--save-masks`` writes and what is
published. A provider with a ``mask_grown(frame, r_px)`` method (the network) grows its own
mask, at its own resolution; the others' masks are dilated here, over the box of their dynamic
pixels only.
"""

from __future__ import annotations

import cv2
import numpy as np

from edge.errors import InputError
from edge.mask.base import MaskProvider
from edge.types import BoolMask, StereoFrame

#: the default margin of a network's masks for the stereo SLAM, px at 1280 wide (12 px at 752)
NETWORK_MARGIN_1280 = 20.0
#: the default margin of a network's masks for the monocular SLAM: none. A monocular map is
#: made and kept from fewer, farther-travelled matches, and the margin's band of static corners
#: around a close object is what it lacks: on the long monocular suite (3 runs) the margin cost
#: Success Rate 93 % -> 67 % (BENCHMARKS.md, "the mask margin belongs to the stereo SLAM").
NETWORK_MARGIN_MONO_1280 = 0.0


def check_margin(px_at_1280: float) -> float:
    """``px_at_1280`` if it is a usable margin, else one clear error."""
    if not np.isfinite(px_at_1280) or px_at_1280 < 0:
        raise InputError(None, f"--mask-margin must be a number of pixels >= 0, "
                               f"got {px_at_1280}")
    return float(px_at_1280)


def margin_px(px_at_1280: float, width: int) -> int:
    """The margin in pixels of an image ``width`` wide."""
    return max(0, round(px_at_1280 * width / 1280.0))


class MarginMask:
    """``inner``'s masks dilated by ``px_at_1280`` (scaled to each frame's width)."""

    def __init__(self, inner: MaskProvider, px_at_1280: float) -> None:
        self.inner = inner
        self.px_at_1280 = check_margin(px_at_1280)
        self._kernels: dict[int, np.ndarray] = {}

    def mask_for(self, frame: StereoFrame) -> BoolMask | None:
        own = getattr(self.inner, "mask_grown", None)
        if callable(own):  # a network grows its mask at its own resolution (OnnxMask)
            grown: BoolMask | None = own(frame, margin_px(self.px_at_1280, frame.left.shape[1]))
            return grown
        mask = self.inner.mask_for(frame)
        if mask is None or not mask.any():
            return mask
        r = margin_px(self.px_at_1280, mask.shape[1])
        if r == 0:
            return mask
        ker = self._kernels.get(r)
        if ker is None:
            ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
            self._kernels[r] = ker
        return grow(mask, ker, r)


def grow(mask: BoolMask, kernel: np.ndarray, r: int) -> BoolMask:
    """``mask`` dilated by ``kernel`` (``(2r + 1)``-square), computed only over the box of its
    dynamic pixels grown by ``r``: nothing farther can change, so the result equals dilating
    the whole image (a 41 px disc over a 1280x720 image cost 11 ms; a small object's box, a
    fraction of that)."""
    u8 = mask.view(np.uint8)
    x, y, w, h = cv2.boundingRect(u8)
    out = np.zeros(mask.shape, np.bool_)
    if w == 0 or h == 0:
        return out
    x0, y0 = max(0, x - r), max(0, y - r)
    x1, y1 = min(mask.shape[1], x + w + r), min(mask.shape[0], y + h + r)
    out[y0:y1, x0:x1] = cv2.dilate(u8[y0:y1, x0:x1], kernel) > 0
    return out
