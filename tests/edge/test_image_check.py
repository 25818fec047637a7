"""Information-free frames: black, saturated and frozen images are recognised, real ones are not."""

from __future__ import annotations

import numpy as np

from edge.image_check import ImageCheck
from edge.types import StereoFrame


def _textured(seed: int, mean: float = 120.0, sigma: float = 40.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(rng.normal(mean, sigma, (480, 752)), 0, 255).astype(np.uint8)


def _frame(i: int, left: np.ndarray, right: np.ndarray | None = None) -> StereoFrame:
    return StereoFrame(i, i * 50_000_000, left, left if right is None else right)


def test_real_frames_pass_even_dim_ones() -> None:
    chk = ImageCheck()
    assert chk.check(_frame(0, _textured(0))) is None
    assert chk.check(_frame(1, _textured(1))) is None
    # a dim room: grey 15 +- 12, texture still there (about a third of the pixels above 20)
    assert chk.check(_frame(2, _textured(2, mean=15.0, sigma=12.0))) is None
    # a bright scene with a few dark features
    assert chk.check(_frame(3, _textured(3, mean=240.0, sigma=20.0))) is None


def test_covered_lens_is_black_and_a_lamp_is_saturated() -> None:
    chk = ImageCheck()
    rng = np.random.default_rng(5)
    covered = np.clip(rng.normal(6.0, 2.0, (480, 752)), 0, 255).astype(np.uint8)  # sensor noise
    assert chk.check(_frame(0, covered)) == "black"
    assert chk.check(_frame(1, np.zeros((480, 752), np.uint8))) == "black"
    assert chk.check(_frame(2, np.full((480, 752), 255, np.uint8))) == "saturated"
    blown = np.full((480, 752), 250, np.uint8)
    blown[::50, ::50] = 0  # a few dark pixels do not make it an image
    assert chk.check(_frame(3, blown)) == "saturated"


def test_frozen_is_the_same_bytes_as_the_previous_frame() -> None:
    chk = ImageCheck()
    a, b = _textured(10), _textured(11)
    assert chk.check(_frame(0, a, b)) is None
    assert chk.check(_frame(1, a.copy(), b.copy())) == "frozen"
    assert chk.check(_frame(2, a.copy(), b.copy())) == "frozen"
    # one grey level changed in one pixel: a new frame
    a2 = a.copy()
    a2[100, 100] ^= 1
    assert chk.check(_frame(3, a2, b)) is None
    # the same buffer object refilled by a driver is compared by content, not identity
    buf = a2.copy()
    assert chk.check(_frame(4, buf, b)) == "frozen"
    buf[:] = _textured(12)
    assert chk.check(_frame(5, buf, b)) is None


def test_stereo_frozen_needs_both_images_unchanged() -> None:
    chk = ImageCheck(stereo=True)
    a, b = _textured(20), _textured(21)
    assert chk.check(_frame(0, a, b)) is None
    assert chk.check(_frame(1, a, _textured(22))) is None
    mono = ImageCheck(stereo=False)
    assert mono.check(_frame(0, a, b)) is None
    assert mono.check(_frame(1, a, _textured(22))) == "frozen"
