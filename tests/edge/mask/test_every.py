"""``--mask-every N``: the provider runs on every N-th frame (by index), its mask reused between."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from edge.errors import InputError
from edge.mask.every import EveryNthMask
from edge.mask.margin import MarginMask
from edge.mask.select import open_mask
from edge.types import BoolMask, RectifiedCamera, StereoFrame
from tests.edge.mask.tiny_model import write_tiny_model


class _Counting:
    """A mask whose one dynamic pixel says which frame it was computed on."""

    def __init__(self) -> None:
        self.calls: list[int] = []

    def mask_for(self, frame: StereoFrame) -> BoolMask | None:
        self.calls.append(frame.index)
        m = np.zeros(frame.left.shape, bool)
        m[0, frame.index % frame.left.shape[1]] = True
        return m


def _frame(i: int, h: int = 4, w: int = 50) -> StereoFrame:
    img = np.zeros((h, w), np.uint8)
    return StereoFrame(index=i, t_ns=i, left=img, right=img)


def test_every_nth_frame_computes_and_the_frames_between_reuse_its_mask() -> None:
    inner = _Counting()
    every = EveryNthMask(inner, 3)
    got = [every.mask_for(_frame(i)) for i in range(7)]
    assert inner.calls == [0, 3, 6]
    assert [int(np.argmax(m[0])) for m in got if m is not None] == [0, 0, 0, 3, 3, 3, 6]
    assert (every.computed, every.reused) == (3, 4)


def test_a_dropped_frame_does_not_stretch_the_reuse_and_a_new_size_is_computed() -> None:
    inner = _Counting()
    every = EveryNthMask(inner, 2)
    for i in (0, 1, 4, 5):  # frames 2 and 3 never came
        every.mask_for(_frame(i))
    every.mask_for(_frame(6, h=8))  # another size
    every.mask_for(_frame(7, h=8))
    assert inner.calls == [0, 4, 6]


def test_one_is_every_frame_and_zero_is_one_clear_error() -> None:
    inner = _Counting()
    every = EveryNthMask(inner, 1)
    for i in range(4):
        every.mask_for(_frame(i))
    assert inner.calls == [0, 1, 2, 3]
    with pytest.raises(InputError, match="--mask-every"):
        EveryNthMask(inner, 0)


def test_open_mask_wraps_the_grown_network_and_says_so(tmp_path: Path) -> None:
    path = write_tiny_model(tmp_path)
    cam = RectifiedCamera(width=128, height=96, fx=100.0, fy=100.0, cx=64.0, cy=48.0,
                          baseline_m=0.1)
    net = open_mask(str(path), recording=None, camera=cam)  # a network: every 2nd by default
    assert isinstance(net.provider, EveryNthMask) and isinstance(net.provider.inner, MarginMask)
    assert net.provider.n == 2 and net.label.endswith("computed every 2 frames")
    assert isinstance(open_mask(str(path), recording=None, camera=cam, every=1).provider,
                      MarginMask)
    assert open_mask(str(path), recording=None, camera=cam, every=3).provider.n == 3  # type: ignore[attr-defined]
    assert not isinstance(open_mask("lk", recording=None, camera=cam).provider, EveryNthMask)
    assert open_mask("none", recording=None, camera=cam, every=2).provider.mask_for(
        _frame(0)) is None
