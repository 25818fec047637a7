"""Stereo matching on synthetic rectified pairs whose disparity is known at every pixel."""

from __future__ import annotations

import numpy as np
import pytest

from edge.features.frontend import StereoFrontend
from edge.features.orb import OrbExtractor
from edge.features.stereo_match import StereoMatchConfig, _zero_mean_ssd, match_stereo
from edge.features.types import LEVEL_SCALE, Keypoints, StereoKeypoints
from tests.edge.features.synthetic import camera, plane_pair

CAM = camera()


def _match(
    disparity: tuple[float, float, float], config: StereoMatchConfig | None = None
) -> StereoKeypoints:
    left, right = plane_pair(480, 752, disparity, seed=7)
    kl, pl = OrbExtractor().extract(left)
    kr, pr = OrbExtractor().extract(right)
    return match_stereo(kl, pl, kr, pr, CAM, config=config)


def _errors(sk: StereoKeypoints, disparity: tuple[float, float, float]) -> np.ndarray:
    a, b, c = disparity
    m = sk.matched
    xy = sk.left.xy[m].astype(np.float64)
    truth = a * xy[:, 0] + b * xy[:, 1] + c
    return (xy[:, 0] - sk.u_right[m]) - truth


@pytest.mark.parametrize("d", [17.0, 23.4, 40.75])
def test_fronto_parallel_plane_gives_its_disparity_and_depth(d: float) -> None:
    sk = _match((0.0, 0.0, d))
    err = _errors(sk, (0.0, 0.0, d))
    octave = sk.left.octave[sk.matched]
    assert sk.matched.mean() >= 0.6
    assert abs(np.median(err)) < 0.05  # unbiased
    assert np.median(np.abs(err)) < 0.2
    assert np.median(np.abs(err[octave == 0])) < 0.15
    wrong = np.abs(err) > LEVEL_SCALE[octave]  # more than one pixel of the keypoint's level
    assert wrong.mean() < 0.03
    depth = sk.depth_m[sk.matched]
    true_depth = CAM.bf / d
    assert np.median(np.abs(depth - true_depth)) < 0.01 * true_depth
    assert np.allclose(depth, CAM.bf / (sk.left.xy[sk.matched, 0] - sk.u_right[sk.matched]))


def test_slanted_plane_gives_its_varying_disparity() -> None:
    plane = (0.03, 0.02, 8.0)  # disparity 8 px top-left to about 40 px bottom-right
    sk = _match(plane)
    err = _errors(sk, plane)
    octave = sk.left.octave[sk.matched]
    assert sk.matched.mean() >= 0.5
    assert np.median(np.abs(err)) < 0.25
    assert (np.abs(err) > LEVEL_SCALE[octave]).mean() < 0.03


def test_unmatched_keypoints_are_nan_and_inputs_are_kept() -> None:
    sk = _match((0.0, 0.0, 23.4))
    assert len(sk) == len(sk.left) == 1200
    assert np.array_equal(np.isnan(sk.u_right), np.isnan(sk.depth_m))
    assert np.all(sk.u_right[sk.matched] <= sk.left.xy[sk.matched, 0])
    assert (~sk.matched).sum() > 0  # keypoints near the left border have no match in view


def test_matches_beyond_the_nearest_depth_are_not_searched() -> None:
    # Disparity 40 px is 1.37 m; searching only beyond 2 m (disparity < 27.5 px) finds
    # no true match, and whatever it matches is far from the truth or absent.
    sk = _match((0.0, 0.0, 40.0), StereoMatchConfig(min_depth_m=2.0))
    assert np.all(sk.depth_m[sk.matched] >= 2.0 - 1e-3)
    assert sk.matched.mean() < 0.05


def test_no_right_keypoints_means_no_matches() -> None:
    left, _ = plane_pair(480, 752, (0.0, 0.0, 10.0))
    kl, pl = OrbExtractor().extract(left)
    sk = match_stereo(kl, pl, Keypoints.empty(), pl, CAM)
    assert not sk.matched.any()


def test_frontend_threads_give_the_same_result_as_serial_and_drop_dynamic_pixels() -> None:
    left, right = plane_pair(480, 752, (0.0, 0.0, 23.4), seed=7)
    dynamic = np.zeros(left.shape, dtype=bool)
    dynamic[100:300, 200:500] = True
    with StereoFrontend(CAM, parallel=True) as par, StereoFrontend(CAM, parallel=False) as ser:
        a = par.process(left, right, dynamic)
        b = ser.process(left, right, dynamic)
    assert np.array_equal(a.stereo.left.xy, b.stereo.left.xy)
    assert np.array_equal(a.stereo.u_right, b.stereo.u_right, equal_nan=True)
    xy = np.rint(a.stereo.left.xy).astype(int)
    assert not dynamic[xy[:, 1], xy[:, 0]].any()
    assert a.timings.extract_ms > 0 and a.timings.match_ms > 0


def test_row_candidates_are_exactly_the_pairs_in_band_and_octave() -> None:
    from edge.features.stereo_match import _row_candidates

    rng = np.random.default_rng(11)

    def random_kps(n: int) -> Keypoints:
        return Keypoints(
            xy=np.stack([rng.uniform(0, 752, n), rng.uniform(0, 480, n)], 1).astype(np.float32),
            octave=rng.integers(0, 8, n).astype(np.int32),
            angle=np.zeros(n, np.float32), response=np.zeros(n, np.float32),
            descriptors=np.zeros((n, 32), np.uint8),
        )

    left, right = random_kps(300), random_kps(400)
    li, rj = _row_candidates(left, right, 480, 2.0)
    assert np.all(np.diff(li) >= 0)  # grouped by left keypoint
    row_l = np.clip(np.rint(left.xy[:, 1]), 0, 479)
    r = 2.0 * LEVEL_SCALE[right.octave]
    lo = np.clip(np.floor(right.xy[:, 1] - r), 0, 479)
    hi = np.clip(np.ceil(right.xy[:, 1] + r), 0, 479)
    brute = {
        (i, j)
        for i in range(len(left))
        for j in range(len(right))
        if lo[j] <= row_l[i] <= hi[j] and abs(int(left.octave[i]) - int(right.octave[j])) <= 1
    }
    got = set(zip(li.tolist(), rj.tolist(), strict=True))
    assert len(got) == li.size  # no pair twice
    assert got == brute


def _ssd_brute(patch: np.ndarray, strip: np.ndarray) -> np.ndarray:
    """Zero-mean SSD of every shift, in float64, the definition written out."""
    s, k, width = strip.shape
    out = np.zeros((s, width - k + 1))
    lz = patch - patch.mean(axis=(1, 2), keepdims=True)
    for o in range(width - k + 1):
        win = strip[:, :, o : o + k]
        out[:, o] = ((lz - (win - win.mean(axis=(1, 2), keepdims=True))) ** 2).sum(axis=(1, 2))
    return out


def test_window_cost_is_the_exact_zero_mean_ssd() -> None:
    """Random, flat, saturated and checkerboard windows: the cost equals the float64
    definition to rounding of the last division (every sum is an exact integer)."""
    rng = np.random.default_rng(11)
    k, n_off = 11, 11
    strips = [rng.integers(0, 256, (300, k, k + n_off - 1)),
              np.full((3, k, k + n_off - 1), 255), np.zeros((3, k, k + n_off - 1)),
              np.indices((k, k + n_off - 1)).sum(axis=0)[None] % 2 * 255]
    strip = np.concatenate([s.reshape(-1, k, k + n_off - 1) for s in strips]).astype(np.float32)
    patch = np.concatenate([rng.integers(0, 256, (300, k, k)), np.full((3, k, k), 255),
                            np.zeros((3, k, k)), np.indices((k, k)).sum(axis=0)[None] % 2 * 255]
                           ).astype(np.float32)
    got = _zero_mean_ssd(patch, strip, n_off)
    want = _ssd_brute(patch.astype(np.float64), strip.astype(np.float64))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-7)


@pytest.mark.parametrize("plane", [(0.0, 0.0, 23.4), (0.03, 0.02, 8.0)])
def test_the_compiled_window_costs_give_the_same_matches_as_numpys(
        plane: tuple[float, float, float], monkeypatch: pytest.MonkeyPatch) -> None:
    from edge import jit

    assert jit.AVAILABLE
    compiled = _match(plane)
    monkeypatch.setattr(jit, "AVAILABLE", False)
    vectorised = _match(plane)
    assert compiled.matched.sum() > 500
    np.testing.assert_array_equal(compiled.u_right, vectorised.u_right)
    np.testing.assert_array_equal(compiled.depth_m, vectorised.depth_m)


@pytest.mark.parametrize("noise", [0.0, 4.0])
def test_the_right_images_noise_floor_drops_noise_corners_and_keeps_the_stereo_matches(
    noise: float,
) -> None:
    # A plane of known disparity whose left half has low contrast (weak corners only there),
    # clean and with camera-like noise (sigma 4, a fresh draw per camera). The right image's
    # FAST low threshold raised above its noise (the front end's default) must leave a clean
    # pair exactly as ORB-SLAM2's fixed threshold does, and on the noisy one take far fewer weak
    # corners there while matching at least as many left keypoints, as accurately; the left
    # image is searched as ORB-SLAM2 does either way.
    d = 23.4
    left, right = plane_pair(480, 752, (0.0, 0.0, d), seed=7)
    rng = np.random.default_rng(2)
    pair = []
    for img in (left, right):
        f = img.astype(np.float32)
        f[:, :376] = 128.0 + 0.25 * (f[:, :376] - 128.0)
        f += rng.normal(0.0, noise, f.shape).astype(np.float32)
        pair.append(np.clip(np.rint(f), 0, 255).astype(np.uint8))
    with StereoFrontend(CAM, parallel=False) as floor, \
            StereoFrontend(CAM, parallel=False, right_noise_floor=None) as fixed:
        a = floor.process(*pair).stereo
        weak_a = floor._right.stats.weak
        b = fixed.process(*pair).stereo
        weak_b = fixed._right.stats.weak
        raised = floor._right.low_thresholds[0]
        assert floor._left.low_thresholds == [7] * len(floor._left.low_thresholds)
    np.testing.assert_array_equal(a.left.xy, b.left.xy)
    if noise == 0.0:
        assert raised == 7
        np.testing.assert_array_equal(a.u_right, b.u_right)
        return
    assert raised >= 11
    assert weak_a < 0.5 * weak_b
    assert a.matched.sum() >= b.matched.sum()
    err = np.abs(_errors(a, (0.0, 0.0, d)))
    assert np.median(err) < 0.25
    assert (err > LEVEL_SCALE[a.left.octave[a.matched]]).mean() < 0.03
