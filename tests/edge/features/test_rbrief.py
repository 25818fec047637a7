"""The compiled ORB descriptor against OpenCV's."""

from __future__ import annotations

import platform

import cv2
import numpy as np
import pytest

from edge import jit
from edge.features import rbrief
from edge.features.orb import EDGE_PX, OrbConfig, OrbExtractor
from edge.features.pyramid import build_pyramid
from tests.edge.features.synthetic import textured


def test_numba_is_there_so_the_kernels_are_what_runs() -> None:
    # numba is a dependency: without it every comparison below would compare OpenCV with itself
    assert jit.AVAILABLE


def _opencv_descriptors(level: np.ndarray, xy: np.ndarray, angle: np.ndarray) -> np.ndarray:
    orb = cv2.ORB.create(nfeatures=1, nlevels=1, edgeThreshold=EDGE_PX, patchSize=31, WTA_K=2)
    kps = [cv2.KeyPoint(float(x), float(y), 31, float(a))
           for (x, y), a in zip(xy, angle, strict=True)]
    out, desc = orb.compute(level, kps)
    assert len(out) == len(kps)
    return np.asarray(desc, np.uint8)


@pytest.mark.parametrize("noise", [0.0, 6.0])
def test_descriptors_equal_opencvs_at_any_angle_and_next_to_the_border(noise: float) -> None:
    rng = np.random.default_rng(5)
    img = textured(240, 320, seed=3, blur=0.8).astype(np.float32)
    img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    pyr = build_pyramid(img)
    for lvl in (0, 2, 5):
        level = pyr.levels[lvl]
        h, w = level.shape
        n = 300
        xy = np.stack([rng.integers(EDGE_PX, w - EDGE_PX, n),
                       rng.integers(EDGE_PX, h - EDGE_PX, n)], axis=1).astype(np.float32)
        xy[:40, 0] = EDGE_PX  # on the border rows and columns a keypoint may take: rotated
        xy[40:80, 1] = h - EDGE_PX - 1  # pattern points then read past the level's edge
        angle = rng.uniform(0, 360, n).astype(np.float32)
        angle[80:120] = rng.integers(0, 8, 40) * 45.0  # exact multiples: rounding ties
        want = _opencv_descriptors(level, xy, angle)
        got = rbrief.rbrief(rbrief.descriptor_blur(level), xy, angle)
        if platform.machine() in ("x86_64", "AMD64"):
            np.testing.assert_array_equal(got, want)
        else:
            # an OpenCV built with fused multiply-adds (aarch64 compilers contract by default)
            # may round a rotated pattern point the other way, now and then: a bit or two
            differing = np.unpackbits(got ^ want, axis=1).sum(axis=1)
            assert (differing == 0).mean() >= 0.99 and differing.max() <= 4


@pytest.mark.parametrize("no_jit", [False, True])
@pytest.mark.parametrize(("size", "noise"), [((480, 752), 1.5), ((720, 1280), 1.5),
                                             ((720, 1280), 4.0)])
def test_the_extractor_gives_the_same_keypoints_with_and_without_the_kernels(
        size: tuple[int, int], noise: float, no_jit: bool,
        monkeypatch: pytest.MonkeyPatch) -> None:
    # The compiled path (descriptors, FAST scores and orientations computed by kernels, no
    # keypoint objects carried) against OpenCV's descriptors and the objects' scores, with the
    # orientation kernel on, or with every kernel off (no_jit: numpy's orientations too); on
    # camera-like noise (sigma 4: tens of thousands of weak corners) as well.
    h, w = size
    rng = np.random.default_rng(1)
    img = textured(h, w, seed=4, blur=0.6).astype(np.float32)
    img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    a, _ = OrbExtractor(OrbConfig(compiled=True)).extract(img)
    if no_jit:
        monkeypatch.setattr(jit, "AVAILABLE", False)
    b, _ = OrbExtractor(OrbConfig(compiled=False)).extract(img)
    assert len(a) > 1000
    for field in ("xy", "octave", "angle", "response", "descriptors"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)


def test_the_pattern_has_256_distinct_pairs_inside_the_patch() -> None:
    p = rbrief.ORB_PAIRS.astype(int)
    assert p.shape == (256, 4)
    assert np.abs(p).max() <= 15  # the 31x31 patch
    assert (np.hypot(p[:, 0], p[:, 1]) <= 15 * np.sqrt(2)).all()
    assert len({tuple(r) for r in p}) == 256
    assert not (p[:, :2] == p[:, 2:]).all(axis=1).any()  # no pair compares a pixel with itself


def test_the_pattern_is_the_one_probing_opencv_finds() -> None:
    from bench.orb_pattern_probe import probe_pairs

    np.testing.assert_array_equal(probe_pairs(), rbrief.ORB_PAIRS)
