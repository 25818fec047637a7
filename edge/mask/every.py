"""``--mask-every N``: a provider asked for a new mask only every ``N`` frames.

A network's mask is the front end's largest cost after ORB (BENCHMARKS.md, "mask on/off"); at
20–30 Hz an object moves a few pixels from one frame to the next, less than the mask's margin
(12 px at 752 wide), so the mask of the frame before covers the object about as well as its
own (measured on the hard, veryhard and staticcam samples: the share of the object covered
changed by less than 0.01, BENCHMARKS.md). With ``N > 1`` the provider runs on a frame whose
index is at least ``N`` past the last one it ran on (so a frame the camera dropped does not
stretch the reuse), and in between the last mask is returned as it is. A frame of another size
always gets its own mask.

A network's default is every 2nd frame: on the 752x480 samples that took the mask's share of the
loop's wall time from 1.19x to 0.96–1.06x with the stereo ATE unchanged (BENCHMARKS.md, session
of 2026-12-21); ``--mask-every 1`` gives every frame its own mask. The ground truth, the L-K
baseline (which needs consecutive frames) and a folder of masks are read every frame.
"""

from __future__ import annotations

from edge.errors import InputError
from edge.mask.base import MaskProvider
from edge.types import BoolMask, StereoFrame

#: ``--mask-every`` of a network unless told otherwise
NETWORK_EVERY = 2


def check_every(n: int) -> int:
    """``n`` if it is a usable ``--mask-every``, else one clear error."""
    if n < 1:
        raise InputError(None, f"--mask-every must be a whole number of frames >= 1, got {n}")
    return n


class EveryNthMask:
    """``inner``'s mask, computed on every ``n``-th frame (by index) and reused in between."""

    def __init__(self, inner: MaskProvider, n: int) -> None:
        self.inner = inner
        self.n = check_every(n)
        self.computed = 0
        self.reused = 0
        self._last: BoolMask | None = None
        self._last_index: int | None = None  # None: nothing computed yet

    def mask_for(self, frame: StereoFrame) -> BoolMask | None:
        last = self._last
        if (self._last_index is not None and 0 <= frame.index - self._last_index < self.n
                and (last is None or last.shape == frame.left.shape)):
            self.reused += 1
            return last
        mask = self.inner.mask_for(frame)
        self._last, self._last_index = mask, frame.index
        self.computed += 1
        return mask
