"""The ORB extractor: spread over the image, counts, descriptors that match under motion."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from edge.features.hamming import hamming_matrix
from edge.features.orb import OrbConfig, OrbExtractor, features_for_size, level_quotas
from edge.features.types import LEVEL_SCALE, N_LEVELS, Keypoints
from tests.edge.features.synthetic import textured


@pytest.fixture(scope="module")
def image() -> np.ndarray:
    return textured(480, 752, seed=1)


@pytest.fixture(scope="module")
def keypoints(image: np.ndarray) -> Keypoints:
    return OrbExtractor().extract(image)[0]


def test_level_quotas_are_a_geometric_series_summing_to_the_target() -> None:
    q = level_quotas(1200, 8, 1.2)
    assert q.sum() == 1200
    assert np.all(np.abs(q[1:-1] / q[:-2] - 1 / 1.2) < 0.02)


def test_target_count_scales_with_image_area() -> None:
    assert features_for_size(752, 480) == 1200
    assert features_for_size(1280, 720) == round(1200 * 1280 * 720 / (752 * 480))
    assert 2900 <= features_for_size(1280, 720) <= 3100  # the paper's 3000 at 1280x720


def test_textured_image_gets_the_target_count_on_every_level(keypoints: Keypoints) -> None:
    assert len(keypoints) == 1200
    assert np.array_equal(np.bincount(keypoints.octave, minlength=N_LEVELS),
                          level_quotas(1200, N_LEVELS, 1.2))


def test_keypoints_cover_the_whole_image(keypoints: Keypoints) -> None:
    # 8 x 5 blocks of 94 x 96 px: every block gets keypoints, none gets a crowd. (Corner blocks
    # get fewer: coarse levels keep 19 level pixels, up to 68 px, off the border.)
    bx = np.clip(keypoints.xy[:, 0] // 94, 0, 7).astype(int)
    by = np.clip(keypoints.xy[:, 1] // 96, 0, 4).astype(int)
    counts = np.bincount(by * 8 + bx, minlength=40)
    assert counts.min() >= 5
    assert counts.max() <= 3 * np.median(counts)


def test_every_grid_cell_with_a_corner_gets_keypoints_when_the_quota_allows(
    image: np.ndarray,
) -> None:
    # 3000 wanted: level 0 gets 652 > its 24 x 15 cells of ~30 px, so every cell holding any
    # FAST corner (even at the low threshold 7) must get at least one level-0 keypoint.
    # (Cells without any are rare: FAST's non-maximum suppression inside a cell's fallback
    # window may keep a corner that the whole-image pass suppressed, so those are not checked.)
    kp, _ = OrbExtractor(OrbConfig(n_features=3000)).extract(image)
    cell_w, cell_h = (752 - 38) / 24, (480 - 38) / 15

    def cells(xy: np.ndarray) -> np.ndarray:
        cx = np.clip((xy[:, 0] - 19) // cell_w, 0, 23).astype(int)
        cy = np.clip((xy[:, 1] - 19) // cell_h, 0, 14).astype(int)
        return np.bincount(cy * 24 + cx, minlength=360)

    fast = cv2.FastFeatureDetector.create(7, True)
    corners = np.asarray(cv2.KeyPoint.convert(fast.detect(image[16:-16, 16:-16]))) + 16
    has_corner = cells(corners) > 0
    got = cells(kp.xy[kp.octave == 0])
    assert has_corner.sum() >= 340  # the texture leaves only a few flat cells
    assert np.all(got[has_corner] >= 1)
    assert got.sum() == level_quotas(3000, N_LEVELS, 1.2)[0]


def test_keypoints_stay_clear_of_the_border_and_carry_valid_fields(
    keypoints: Keypoints, image: np.ndarray
) -> None:
    h, w = image.shape
    margin = 19 * LEVEL_SCALE[keypoints.octave] - 1
    assert np.all(keypoints.xy[:, 0] >= margin) and np.all(keypoints.xy[:, 0] <= w - 1 - margin)
    assert np.all(keypoints.xy[:, 1] >= margin) and np.all(keypoints.xy[:, 1] <= h - 1 - margin)
    assert np.all((keypoints.angle >= 0) & (keypoints.angle < 360))
    assert np.all(keypoints.response >= 7)
    assert keypoints.descriptors.dtype == np.uint8 and keypoints.descriptors.shape == (1200, 32)


def test_count_scales_with_resolution() -> None:
    kp, _ = OrbExtractor().extract(textured(720, 1280, seed=2))
    assert len(kp) == features_for_size(1280, 720)


def test_explicit_target_and_fine_texture_without_full_resolution_corners() -> None:
    # A texture too fine for FAST at level 0 (1-px stripes pattern): the unfilled quota moves on
    # to the coarser levels, so the total is still met.
    rng = np.random.default_rng(3)
    fine = (rng.random((480, 752)) < 0.5).astype(np.uint8) * 255
    kp, _ = OrbExtractor(OrbConfig(n_features=800)).extract(fine)
    assert len(kp) == 800


def test_flat_and_tiny_images_give_no_keypoints() -> None:
    ex = OrbExtractor()
    assert len(ex.extract(np.full((480, 752), 90, np.uint8))[0]) == 0
    assert len(ex.extract(np.zeros((30, 30), np.uint8))[0]) == 0


def _mutual_matches(
    a: Keypoints, b: Keypoints, max_dist: int = 40
) -> tuple[np.ndarray, np.ndarray]:
    d = hamming_matrix(a.descriptors, b.descriptors)
    ab, ba = d.argmin(axis=1), d.argmin(axis=0)
    ia = np.flatnonzero((ba[ab] == np.arange(len(a))) & (d.min(axis=1) < max_dist))
    return ia, ab[ia]


def test_matching_a_translated_image_finds_the_true_shift() -> None:
    big = textured(520, 800, seed=4)
    dx, dy = 11, 7
    a = big[20:500, 20:772]
    b = big[20 - dy : 500 - dy, 20 - dx : 772 - dx]  # content moves by (+dx, +dy)
    ex = OrbExtractor()
    ka, kb = ex.extract(a)[0], ex.extract(b)[0]
    ia, ib = _mutual_matches(ka, kb)
    assert len(ia) >= 0.5 * len(ka)
    shift = kb.xy[ib] - ka.xy[ia]
    scale = LEVEL_SCALE[ka.octave[ia]]
    # Within one pixel of the keypoint's level (positions are quantised to level pixels).
    good = np.all(np.abs(shift - [dx, dy]) <= scale[:, None] + 0.01, axis=1)
    assert good.mean() >= 0.9
    # Level-0 keypoints are found at exactly the shifted pixel.
    l0 = (ka.octave[ia] == 0) & (kb.octave[ib] == 0)
    assert np.array_equal(np.median(shift[l0], axis=0), [dx, dy])


def test_descriptors_are_rotation_invariant() -> None:
    # Rotating the image by 90 degrees rotates each keypoint's angle and leaves its descriptor
    # (nearly) unchanged: most mutual matches land where the rotation maps the keypoint.
    a = textured(600, 600, seed=5)
    b = np.ascontiguousarray(np.rot90(a))  # counter-clockwise: (x, y) -> (y, W - 1 - x)
    ex = OrbExtractor(OrbConfig(n_features=1000))
    ka, kb = ex.extract(a)[0], ex.extract(b)[0]
    ia, ib = _mutual_matches(ka, kb, max_dist=64)
    mapped = np.stack([ka.xy[ia, 1], 599 - ka.xy[ia, 0]], axis=1)
    err = np.linalg.norm(kb.xy[ib] - mapped, axis=1)
    correct = err <= 1.5 * LEVEL_SCALE[ka.octave[ia]]
    assert correct.sum() >= 0.3 * len(ka)
    # Angles turn by -90 degrees (y points down, so a counter-clockwise image rotation is -90).
    turn = np.mod(kb.angle[ib[correct]] - ka.angle[ia[correct]], 360.0)
    assert np.median(np.abs(turn - 270.0)) < 10.0


def test_excluded_pixels_get_no_keypoints_and_the_count_is_met_elsewhere(
    image: np.ndarray,
) -> None:
    exclude = np.zeros(image.shape, dtype=bool)
    exclude[:, :376] = True
    kp, _ = OrbExtractor().extract(image, exclude=exclude)
    assert np.all(np.rint(kp.xy[:, 0]) >= 376)
    assert len(kp) >= 0.95 * 1200


def test_exclude_mask_of_the_wrong_size_is_refused(image: np.ndarray) -> None:
    with pytest.raises(ValueError, match="does not match"):
        OrbExtractor().extract(image, exclude=np.zeros((10, 10), dtype=bool))


def test_strong_candidates_are_exactly_what_fast_at_the_high_threshold_finds(
    image: np.ndarray,
) -> None:
    # One FAST pass at the low threshold stands for the two thresholds: its corners scoring
    # >= 20 must be exactly FAST(20)'s corners (same positions), on every level.
    ex = OrbExtractor()
    pyramid = ex.extract(image)[1]
    cand = ex._candidates(pyramid)
    assert cand is not None
    _, xy, resp, level, cell = cand
    fast20 = cv2.FastFeatureDetector.create(20, True)
    for lvl, img in enumerate(pyramid.levels):
        o = 16  # the interior FAST is run on (EDGE_PX - 3)
        ref = np.asarray(cv2.KeyPoint.convert(fast20.detect(img[o:-o, o:-o]))).reshape(-1, 2) + o
        got = xy[(level == lvl) & (resp >= 20)]
        assert {tuple(p) for p in got.tolist()} == {tuple(p) for p in ref.tolist()}, lvl
    # Weak corners are kept only in cells without a strong one (cells are numbered across levels).
    weak = resp < 20
    assert weak.any()
    assert not set(cell[weak].tolist()) & set(cell[~weak].tolist())


def _one_pass_candidates(
    pyramid: object, fast_low: list[int], fast_high: int = 20, cell_px: float = 30.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The definition the extractor implements faster: ONE FAST pass at the level's low
    threshold (``fast_low[level]``) over each level's interior, weak corners kept only in cells
    without a strong one. Returns the level positions, scores and levels in FAST's order."""
    from edge.features.grid import CellGrid
    from edge.features.orb import EDGE_PX

    xys, resps, lvls = [], [], []
    for lvl, img in enumerate(pyramid.levels):  # type: ignore[attr-defined]
        lh, lw = img.shape
        if lh <= 2 * EDGE_PX + 1 or lw <= 2 * EDGE_PX + 1:
            continue
        o = EDGE_PX - 3
        det = cv2.FastFeatureDetector.create(fast_low[lvl], True)
        kps = det.detect(img[o : lh - o, o : lw - o])
        if not kps:
            continue
        xy = np.asarray(cv2.KeyPoint.convert(kps), np.float32).reshape(-1, 2) + o
        resp = np.array([k.response for k in kps], np.float32)
        grid = CellGrid.covering(EDGE_PX, EDGE_PX, lw - 2 * EDGE_PX, lh - 2 * EDGE_PX, cell_px)
        cell = grid.cell_of(xy)
        occupied = np.zeros(grid.rows * grid.cols, bool)
        occupied[cell[resp >= fast_high]] = True
        keep = (resp >= fast_high) | ~occupied[cell]
        xys.append(xy[keep])
        resps.append(resp[keep])
        lvls.append(np.full(int(keep.sum()), lvl))
    return np.concatenate(xys), np.concatenate(resps), np.concatenate(lvls)


@pytest.mark.parametrize("noise", [0.0, 1.5, 4.0])
@pytest.mark.parametrize("one_pass", [False, True])
def test_candidates_equal_one_low_threshold_pass_filtered_by_cell(
    image: np.ndarray, noise: float, one_pass: bool
) -> None:
    # Two passes run the low threshold only on cells without a strong corner, in padded
    # rectangles; either way the result must be exactly that of one low-threshold pass over the
    # whole level (same corners, same order), on an image with flat areas (few strong cells)
    # and noise (many weak corners). The low threshold is ORB-SLAM2's 7 where the level is
    # clean and raised above the noise where it is not (sigma 4: on the finest levels).
    rng = np.random.default_rng(3)
    img = image.astype(np.float32)
    img[:, :300] = cv2.GaussianBlur(img[:, :300], (0, 0), 6.0)  # weak texture on the left
    img += rng.standard_normal(img.shape).astype(np.float32) * noise
    img8 = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    ex = OrbExtractor(OrbConfig(noise_floor=3.0))
    pyramid = ex.extract(img8)[1]
    default = OrbExtractor()  # ORB-SLAM2's fixed low threshold, noise or not
    default.extract(img8)
    assert default.low_thresholds == [7] * N_LEVELS
    ex._pass_ms = {(lvl, way): 0.0 if way == one_pass else 1.0
                   for lvl in range(N_LEVELS) for way in (False, True)}
    ex._images = 1  # not a retry image: each level takes the "cheaper" way set above
    cand = ex._candidates(pyramid)
    assert cand is not None
    _, xy, resp, level, _ = cand
    low = ex.low_thresholds
    if noise == 4.0:
        assert low[0] >= 11 and low[-1] == 7, low
    else:
        assert low == [7] * N_LEVELS, low
    ref_xy, ref_resp, ref_level = _one_pass_candidates(pyramid, low)
    assert (resp < 20).sum() > 100  # the weak pass did find corners
    np.testing.assert_array_equal(level, ref_level)
    np.testing.assert_array_equal(xy, ref_xy)
    np.testing.assert_array_equal(resp, ref_resp)
    assert all(ex._pass_ms[lvl, not one_pass] == 1.0 for lvl in range(N_LEVELS))  # unused way
    assert ex.stats.candidates == len(resp)
    assert ex.stats.weak == int((resp < 20).sum())
