"""``--mask-margin``: masks grown by a margin (px at 1280 wide) before keypoints are dropped."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from edge.errors import InputError
from edge.mask.margin import MarginMask, margin_px
from edge.mask.model import OnnxMask
from edge.mask.select import open_mask
from edge.types import BoolMask, RectifiedCamera, StereoFrame
from tests.edge.mask.tiny_model import write_tiny_model


class _Square:
    """A known mask: one dynamic pixel block."""

    def __init__(self, h: int, w: int) -> None:
        self.m = np.zeros((h, w), bool)
        self.m[40:50, 60:70] = True

    def mask_for(self, frame: StereoFrame) -> BoolMask | None:
        return self.m.copy()


def _frame(h: int, w: int) -> StereoFrame:
    img = np.zeros((h, w), np.uint8)
    return StereoFrame(index=0, t_ns=0, left=img, right=img)


def test_the_margin_grows_the_mask_by_its_radius_scaled_with_the_width() -> None:
    h, w = 120, 640  # half of 1280: 20 px at 1280 is 10 px here
    out = MarginMask(_Square(h, w), 20.0).mask_for(_frame(h, w))
    assert out is not None and out.dtype == np.bool_
    assert out[40:50, 60:70].all()
    assert out[45, 60 - 10] and not out[45, 60 - 11]  # 10 px left of the block, not 11
    assert out[50 + 9, 65] and not out[50 + 11, 65]
    assert not out[40 - 8, 60 - 8]  # the corner grows round, not square
    assert margin_px(20.0, 1280) == 20 and margin_px(20.0, 752) == 12


def test_no_mask_and_an_empty_mask_pass_through() -> None:
    class _Empty:
        def mask_for(self, frame: StereoFrame) -> BoolMask | None:
            return np.zeros((10, 10), bool)

    class _None:
        def mask_for(self, frame: StereoFrame) -> BoolMask | None:
            return None

    assert not MarginMask(_Empty(), 20).mask_for(_frame(10, 10)).any()  # type: ignore[union-attr]
    assert MarginMask(_None(), 20).mask_for(_frame(10, 10)) is None


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_a_bad_margin_is_one_clear_error(bad: float) -> None:
    with pytest.raises(InputError, match="--mask-margin"):
        MarginMask(_Square(10, 10), bad)
    cam = RectifiedCamera(width=128, height=96, fx=100.0, fy=100.0, cx=64.0, cy=48.0,
                          baseline_m=0.1)
    with pytest.raises(InputError, match="--mask-margin"):
        open_mask("none", recording=None, camera=cam, margin=bad)


def test_a_network_gets_the_default_margin_and_the_others_none(tmp_path: Path) -> None:
    path = write_tiny_model(tmp_path)
    cam = RectifiedCamera(width=128, height=96, fx=100.0, fy=100.0, cx=64.0, cy=48.0,
                          baseline_m=0.1)
    net = open_mask(str(path), recording=None, camera=cam, every=1)
    assert isinstance(net.provider, MarginMask) and isinstance(net.provider.inner, OnnxMask)
    assert "margin 2 px (20 at 1280 wide)" in net.label  # the camera is 128 px wide
    raw = open_mask(str(path), recording=None, camera=cam, margin=0, every=1)
    assert isinstance(raw.provider, OnnxMask)
    lk = open_mask("lk", recording=None, camera=cam)
    assert not isinstance(lk.provider, MarginMask)
    grown = open_mask("lk", recording=None, camera=cam, margin=8)
    assert isinstance(grown.provider, MarginMask) and "(8 at 1280 wide)" in grown.label
    # the monocular SLAM's default for a network is no margin; a margin given still applies
    mono = open_mask(str(path), recording=None, camera=cam, every=1, mono=True)
    assert isinstance(mono.provider, OnnxMask) and "margin" not in mono.label
    mono8 = open_mask(str(path), recording=None, camera=cam, margin=8, every=1, mono=True)
    assert isinstance(mono8.provider, MarginMask) and "(8 at 1280 wide)" in mono8.label
    # the grown network mask covers the raw one and more
    img = np.full((96, 128), 40, np.uint8)
    img[:, :40] = 210
    f = StereoFrame(index=0, t_ns=0, left=img, right=img)
    a, b = raw.provider.mask_for(f), net.provider.mask_for(f)
    assert a is not None and b is not None
    assert (b >= a).all() and b.sum() > a.sum()


@pytest.mark.parametrize("seed", range(4))
def test_growing_only_the_box_of_the_mask_equals_dilating_the_whole_image(seed: int) -> None:
    import cv2

    from edge.mask.margin import grow

    rng = np.random.default_rng(seed)
    mask = np.zeros((120, 200), bool)
    for _ in range(3):  # blobs anywhere, the image border included
        y, x = rng.integers(0, 120), rng.integers(0, 200)
        mask[max(0, y - 5):y + 6, max(0, x - 8):x + 9] = True
    r = int(rng.integers(1, 15))
    ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    full = cv2.dilate(mask.view(np.uint8), ker) > 0
    np.testing.assert_array_equal(grow(mask, ker, r), full)
    assert not grow(np.zeros_like(mask), ker, r).any()


def test_a_network_grows_its_mask_at_its_own_resolution_like_the_image_dilation(
    tmp_path: Path,
) -> None:
    """A 64x48 network on a 256x192 image, margin 8 px: the probability is dilated at the
    network's size (2 px there). The mask covers the raw one and matches the full-size
    dilation of the raw mask within a network pixel."""
    import cv2

    from edge.mask.margin import grow

    path = write_tiny_model(tmp_path, h=48, w=64)
    cam = RectifiedCamera(width=256, height=192, fx=100.0, fy=100.0, cx=128.0, cy=96.0,
                          baseline_m=0.1)
    raw = open_mask(str(path), recording=None, camera=cam, margin=0, every=1)
    net = open_mask(str(path), recording=None, camera=cam, margin=40.0)  # 8 px at 256 wide
    assert "margin 8 px" in net.label
    img = np.full((192, 256), 40, np.uint8)
    cv2.circle(img, (128, 96), 30, 210, -1)
    f = StereoFrame(index=0, t_ns=0, left=img, right=img)
    a, b = raw.provider.mask_for(f), net.provider.mask_for(f)
    assert a is not None and b is not None and a.any()
    ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (17, 17))
    full = grow(a, ker, 8)
    assert (b >= a).all()
    iou = (b & full).sum() / (b | full).sum()
    assert iou > 0.9
    # within a network pixel (4 px here) of the full-size growth, everywhere
    dist_out = cv2.distanceTransform((~full).view(np.uint8), cv2.DIST_L2, 5)
    dist_in = cv2.distanceTransform(full.view(np.uint8), cv2.DIST_L2, 5)
    assert dist_out[b].max() <= 4.5 and dist_in[~b].max() <= 4.5


def test_a_lower_threshold_drops_keypoints_where_the_network_is_unsure(tmp_path: Path) -> None:
    """The tiny network's probability is ``sigmoid(80 (pixel / 255 - 0.5))``: 0 on a dark band,
    about 0.31 on a band of 125, 1 on a bright band. By default (the manifest's 0.5, stereo or
    mono) the middle band is static; with ``--mask-threshold 0.2`` it is dynamic."""
    path = write_tiny_model(tmp_path)
    cam = RectifiedCamera(width=96, height=72, fx=100.0, fy=100.0, cx=48.0, cy=36.0,
                          baseline_m=0.1)
    img = np.full((72, 96), 40, np.uint8)
    img[:, 32:64] = 125
    img[:, 64:] = 210
    f = StereoFrame(index=0, t_ns=0, left=img, right=img)

    def band(choice: object) -> tuple[float, float, float]:
        m = choice.provider.mask_for(f)  # type: ignore[attr-defined]
        assert m is not None
        return float(m[:, 4:28].mean()), float(m[:, 36:60].mean()), float(m[:, 68:92].mean())

    for mono in (False, True):
        default = open_mask(str(path), recording=None, camera=cam, margin=0, every=1, mono=mono)
        assert band(default) == (0.0, 0.0, 1.0) and "p > 0.5" in default.label
        low = open_mask(str(path), recording=None, camera=cam, margin=0, every=1, mono=mono,
                        threshold=0.2)
        assert band(low) == (0.0, 1.0, 1.0) and "p > 0.2" in low.label
    high = open_mask(str(path), recording=None, camera=cam, margin=0, every=1, threshold=0.4)
    assert band(high) == (0.0, 0.0, 1.0)


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.2, float("nan")])
def test_a_bad_mask_threshold_is_one_clear_error(bad: float, tmp_path: Path) -> None:
    path = write_tiny_model(tmp_path)
    cam = RectifiedCamera(width=96, height=72, fx=100.0, fy=100.0, cx=48.0, cy=36.0,
                          baseline_m=0.1)
    with pytest.raises(InputError, match="--mask-threshold must be a probability"):
        open_mask(str(path), recording=None, camera=cam, threshold=bad)


def test_a_mask_threshold_for_masks_without_a_probability_is_refused() -> None:
    cam = RectifiedCamera(width=96, height=72, fx=100.0, fy=100.0, cx=48.0, cy=36.0,
                          baseline_m=0.1)
    with pytest.raises(InputError, match="--mask-threshold applies to a network"):
        open_mask("lk", recording=None, camera=cam, threshold=0.3)


def test_mask_threshold_model_is_the_manifests_own(tmp_path: Path) -> None:
    from edge.mask.drop_threshold import parse_threshold

    assert parse_threshold("model") is None and parse_threshold("0.3") == 0.3
    with pytest.raises(InputError, match="'model'"):
        parse_threshold("half")
    with pytest.raises(InputError, match="between 0 and 1"):
        parse_threshold("1.5")
    path = write_tiny_model(tmp_path, threshold=0.45)
    cam = RectifiedCamera(width=96, height=72, fx=100.0, fy=100.0, cx=48.0, cy=36.0,
                          baseline_m=0.1)
    own = open_mask(str(path), recording=None, camera=cam, margin=0, every=1)
    assert own.provider.threshold == 0.45  # type: ignore[attr-defined]
    assert "p > 0.45" in own.label
