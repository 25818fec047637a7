"""Stereo matching of ORB keypoints on a RECTIFIED pair (ORB-SLAM2's ``ComputeStereoMatches``).

The images must be rectified: a point seen at row ``v`` in the left image is at the same row in
the right one, at ``u_right = u_left - disparity`` with ``disparity = fx * b / depth >= 0``.

Per left keypoint (all steps vectorised over keypoints):

1. candidates: right keypoints whose row band ``y_r ± 2 * scale(octave_r)`` contains the left row,
   with octave within one of the left's and ``u_right`` in ``[u_left - fx*b/z_min, u_left]``;
2. the candidate with the smallest Hamming distance, kept if below ``max_hamming`` (75);
3. sub-pixel refinement on the left keypoint's pyramid level: the 11x11 window around the left
   keypoint is compared with right windows at ``-5..+5`` px around the match; a parabola through
   the best cost and its two neighbours gives the sub-pixel offset; the best at the edge of the
   search or an offset ``|Δ| > 1`` rejects the match;
4. matches whose window distance exceeds ``1.5 * 1.4 * median`` (a robust sigma estimate) are
   dropped;
5. ``depth = fx * b / disparity``; a disparity that comes out ``<= 0`` after refinement is rejected
   (ORB-SLAM2 clamps it to 0.01 px instead, i.e. a point at a huge depth).

Cost (one core, 752x480, ~1200 keypoints a side): candidate pairs come straight out of
``(row, octave)`` buckets, so the octave test costs nothing; the refinement gathers every window
of every level in one indexing step on the pyramids' flat buffers (one contiguous row copy per
window row) and the zero-mean SSD of all 11 shifts comes from exact integer sums, the cross terms
from one batched product: about 3.3 ms in all, from about 5.5 ms with a loop over levels and
per-pixel gathers (1280x720, ~2,300 refined matches: about 8 ms with the runtime's allocator
setting, :mod:`edge.native_tuning`)
(``python -m bench.frontend_speed``).

Where this departs from ORB-SLAM2, and why (measured on the rendered static_book and easy_dragon
scenes, 752x480, noise sigma 1.5, against the renderer's true disparity, 3 frames each):

* the window cost is the SSD of *zero-mean* windows (each window minus its mean), not the SAD of
  windows minus their centre pixel: the centre pixel carries the full image noise into all 121
  differences. Median disparity error: 0.40 px with ORB-SLAM2's cost, 0.12 px with zero-mean
  SAD, 0.076 px with zero-mean SSD, whose parabola fit is also the natural one (SSD is quadratic
  near its minimum); matches off by more than one level pixel: 2.3 % -> 1.1-2.1 %;
* the outlier test of step 4 is applied to the RMS distance ``sqrt(SSD / 121)``, which scales like
  a SAD, so ``1.5 * 1.4 * median`` keeps ORB-SLAM2's meaning (on the SSD itself it would reject
  about 20 % more matches).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from edge import jit
from edge.features.hamming import hamming_indexed
from edge.features.pyramid import ImagePyramid
from edge.features.types import LEVEL_SCALE, N_LEVELS, Keypoints, StereoKeypoints
from edge.types import RectifiedCamera

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StereoMatchConfig:
    """Stereo matching settings (defaults: ORB-SLAM2's)."""

    #: Accept the best descriptor only if its distance is below this ((TH_HIGH + TH_LOW) / 2).
    max_hamming: int = 75
    #: Nearest depth searched, metres; None means one baseline (disparity up to ``fx``).
    min_depth_m: float | None = None
    #: Rows searched: ``±row_band * scale`` of the right keypoint's octave.
    row_band: float = 2.0
    #: Half size of the refinement window (5 gives 11x11).
    window_half: int = 5
    #: Half range of the refinement search, pixels of the level.
    search_half: int = 5
    #: Matches whose RMS window distance exceeds this times the median are dropped (1.5 * 1.4).
    outlier_factor: float = 2.1


def match_stereo(
    left: Keypoints,
    left_pyramid: ImagePyramid,
    right: Keypoints,
    right_pyramid: ImagePyramid,
    camera: RectifiedCamera,
    *,
    config: StereoMatchConfig | None = None,
) -> StereoKeypoints:
    """Match ``left`` keypoints into the right image of a rectified pair.

    Args:
        left, right: keypoints of the left and right images (level-0 coordinates).
        left_pyramid, right_pyramid: the pyramids they were extracted from (same sizes).
        camera: the rectified stereo camera (``fx``, ``baseline_m``).
        config: settings; ORB-SLAM2's by default.

    Returns:
        ``StereoKeypoints`` over ``left`` (same order), ``u_right`` and ``depth_m`` NaN where no
        match passed every test.
    """
    cfg = config or StereoMatchConfig()
    n = len(left)
    u_right = np.full(n, np.nan, dtype=np.float32)
    depth = np.full(n, np.nan, dtype=np.float32)
    if n == 0 or len(right) == 0:
        return StereoKeypoints(left=left, u_right=u_right, depth_m=depth)
    min_depth = cfg.min_depth_m if cfg.min_depth_m is not None else camera.baseline_m
    max_disp = camera.bf / min_depth

    li, rj = _row_candidates(left, right, left_pyramid.levels[0].shape[0], cfg.row_band)
    disp = left.xy[li, 0] - right.xy[rj, 0]  # octaves within one: _row_candidates saw to it
    ok = (disp >= 0.0) & (disp <= max_disp)
    li, rj = li[ok], rj[ok]
    if li.size == 0:
        return StereoKeypoints(left=left, u_right=u_right, depth_m=depth)
    dist = hamming_indexed(left.descriptors, li, right.descriptors, rj)
    # Best candidate per left keypoint. Pairs come grouped by left keypoint (li is sorted), so a
    # segmented minimum of (distance, right index) packed in one integer finds it in O(pairs).
    starts = np.flatnonzero(np.concatenate(([True], li[1:] != li[:-1])))
    packed = dist.astype(np.int64) << 32 | rj.astype(np.int64)
    best = np.minimum.reduceat(packed, starts)
    best_dist = best >> 32
    keep = best_dist < cfg.max_hamming
    li = li[starts][keep]
    rj = (best[keep] & 0xFFFFFFFF).astype(np.intp)

    u_ref, rms = _refine(left, li, right.xy[rj, 0], left_pyramid, right_pyramid, cfg=cfg)
    good = np.isfinite(u_ref)
    disp_ref = left.xy[li, 0] - u_ref
    good &= (disp_ref > 0.0) & (disp_ref <= max_disp)
    if good.any():
        limit = cfg.outlier_factor * float(np.median(rms[good]))
        good &= rms <= limit
    li, u_ref, disp_ref = li[good], u_ref[good], disp_ref[good]
    u_right[li] = u_ref
    depth[li] = camera.bf / disp_ref
    log.debug("stereo: %d of %d left keypoints matched", li.size, n)
    return StereoKeypoints(left=left, u_right=u_right, depth_m=depth)


def _row_candidates(
    left: Keypoints, right: Keypoints, height: int, row_band: float
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """All ``(left, right)`` index pairs whose right row band covers the left keypoint's row and
    whose octaves differ by at most one, grouped by left keypoint (``li`` ascending).

    Each right keypoint is listed under every ``(row, octave)`` bucket it covers, buckets sorted
    by ``row * N_LEVELS + octave``: a left keypoint's candidates (its row, octave ``o - 1`` to
    ``o + 1``) are then ONE contiguous run of the sorted list.
    """
    r = row_band * LEVEL_SCALE[right.octave]
    y = right.xy[:, 1].astype(np.float64)
    lo = np.clip(np.floor(y - r), 0, height - 1).astype(np.int64)
    hi = np.clip(np.ceil(y + r), 0, height - 1).astype(np.int64)
    span = hi - lo + 1
    owner = np.repeat(np.arange(len(right)), span)
    rows = np.repeat(lo, span) + (np.arange(owner.size) - np.repeat(np.cumsum(span) - span, span))
    n_oct = N_LEVELS
    bucket = rows * n_oct + right.octave[owner]
    by_bucket = np.argsort(bucket, kind="stable")
    items = owner[by_bucket]
    ptr = np.zeros(height * n_oct + 1, dtype=np.int64)
    np.cumsum(np.bincount(bucket, minlength=height * n_oct), out=ptr[1:])

    row_l = np.clip(np.rint(left.xy[:, 1]), 0, height - 1).astype(np.int64)
    o = left.octave.astype(np.int64)
    first = row_l * n_oct + np.maximum(o - 1, 0)
    last = row_l * n_oct + np.minimum(o + 1, n_oct - 1)  # inclusive
    begin = ptr[first]
    count = ptr[last + 1] - begin
    li = np.repeat(np.arange(len(left)), count)
    within = np.arange(li.size) - np.repeat(np.cumsum(count) - count, count)
    rj = items[np.repeat(begin, count) + within]
    return li.astype(np.intp), rj.astype(np.intp)


def _refine(
    left: Keypoints,
    li: NDArray[np.intp],
    u_right0: NDArray[np.float32],
    left_pyramid: ImagePyramid,
    right_pyramid: ImagePyramid,
    *,
    cfg: StereoMatchConfig,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sub-pixel ``u_right`` (level 0, NaN if rejected) and RMS window distance, each ``(m,)``.

    All levels at once: the left windows and right strips are gathered from the pyramids' flat
    buffers with one index computation (each match on its left keypoint's level).
    """
    w, span = cfg.window_half, cfg.search_half
    k = 2 * w + 1
    n_off = 2 * span + 1
    m = li.size
    u_out = np.full(m, np.nan, dtype=np.float64)
    rms_out = np.full(m, np.inf, dtype=np.float64)
    if m == 0:
        return u_out, rms_out
    octave = left.octave[li]
    sx, sy = left_pyramid.scale_x[octave], left_pyramid.scale_y[octave]
    xy_l = left.xy[li].astype(np.float64)
    ul = np.rint((xy_l[:, 0] + 0.5) / sx - 0.5).astype(np.int64)
    vl = np.rint((xy_l[:, 1] + 0.5) / sy - 0.5).astype(np.int64)
    ur0 = np.rint((u_right0.astype(np.float64) + 0.5) / sx - 0.5).astype(np.int64)
    heights = np.array([lv.shape[0] for lv in right_pyramid.levels], dtype=np.int64)[octave]
    wid = right_pyramid.widths[octave]
    inside = (
        (vl - w >= 0) & (vl + w < heights) & (ul - w >= 0) & (ul + w < wid)
        & (ur0 - span - w >= 0) & (ur0 + span + w < wid)
    )
    sel = np.flatnonzero(inside)
    if sel.size == 0:
        return u_out, rms_out
    octave, ul, vl, ur0, wid = octave[sel], ul[sel], vl[sel], ur0[sel], wid[sel]
    top = vl - w
    start_l = left_pyramid.offsets[octave] + top * left_pyramid.widths[octave] + (ul - w)
    start_r = right_pyramid.offsets[octave] + top * wid + (ur0 - span - w)
    if jit.AVAILABLE:
        cost = np.empty((sel.size, n_off), np.float64)
        _zero_mean_ssd_kernel(left_pyramid.flat, right_pyramid.flat, start_l, start_r, wid,
                              k, cost)
    else:
        # One fancy index per window ROW: a (len, width) strided view of the flat buffer turns
        # each row start into a contiguous copy (3x faster than indexing every pixel).
        row_off = np.arange(k, dtype=np.int64)[None, :] * wid[:, None]  # (s, k)
        rows_l = _rows(left_pyramid.flat, k)[start_l[:, None] + row_off]
        rows_r = _rows(right_pyramid.flat, k + n_off - 1)[start_r[:, None] + row_off]
        patch_l = rows_l.astype(np.float32)  # (s, k, k)
        strip_r = rows_r.astype(np.float32)  # (s, k, k + n_off - 1)
        cost = _zero_mean_ssd(patch_l, strip_r, n_off)  # (s, n_off)
    best = np.argmin(cost, axis=1)
    interior = (best > 0) & (best < n_off - 1)
    rows = np.arange(sel.size)
    bi = np.clip(best, 1, n_off - 2)
    d1, d2, d3 = cost[rows, bi - 1], cost[rows, bi], cost[rows, bi + 1]
    denom = 2.0 * (d1 + d3 - 2.0 * d2)
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = np.where(denom > 0, (d1 - d3) / denom, np.inf)
    ok = interior & (np.abs(delta) <= 1.0)
    u_level = ur0 + (best - span) + delta
    scale = sx[sel]
    u_out[sel[ok]] = (u_level[ok] + 0.5) * scale[ok] - 0.5
    rms_out[sel[ok]] = np.sqrt(cost[rows, best][ok] / (k * k))
    return u_out, rms_out


def _zero_mean_ssd(
    patch_l: NDArray[np.float32], strip_r: NDArray[np.float32], n_off: int
) -> NDArray[np.float64]:
    """SSD of zero-mean windows: ``(s, k, k)`` left patches against ``n_off`` right shifts.

    ``strip_r`` is ``(s, k, k + n_off - 1)``; window ``o`` is ``strip_r[:, :, o:o + k]``. Both
    hold integer grey levels. With ``n = k * k``, ``L' = L - mean(L)``, ``R'_o = R_o -
    mean(R_o)``: ``n SSD_o = (n sum L^2 - (sum L)^2) + (n sum R_o^2 - (sum R_o)^2) -
    2 (n sum L R_o - sum L sum R_o)``. Every sum is an integer below ``2**24`` (``121 * 255**2``),
    so float32 products and sums are exact in any order and the combination in float64 is
    exact too: the cost is exact (to the last division), whatever the summation order. The
    cross sums ``sum L R_o`` are the diagonals of the batched product ``L^T R`` ``(s, k, k +
    n_off - 1)`` (one BLAS call per window; the fastest of the layouts tried). Returns
    ``(s, n_off)`` float64, non-negative.
    """
    s, k, _ = patch_l.shape
    n = k * k
    prod = np.matmul(patch_l.transpose(0, 2, 1), strip_r)  # [s, c, x] = sum_r L[r, c] R[r, x]
    lr = prod[:, 0, :n_off].copy()
    for c in range(1, k):
        lr += prod[:, c, c : c + n_off]
    flat = patch_l.reshape(s, n)
    sl = flat.sum(axis=1, dtype=np.float64)
    sll = np.einsum("sx,sx->s", flat, flat).astype(np.float64)
    # column sums of the strip and their running sums give every window's sums
    c1 = np.zeros((s, k + n_off), np.float64)
    np.cumsum(np.einsum("srx->sx", strip_r), axis=1, out=c1[:, 1:])
    c2 = np.zeros((s, k + n_off), np.float64)
    np.cumsum(np.einsum("srx,srx->sx", strip_r, strip_r), axis=1, out=c2[:, 1:])
    sr = c1[:, k:] - c1[:, :n_off]
    srr = c2[:, k:] - c2[:, :n_off]
    n_ssd = ((n * sll - sl * sl)[:, None] + (n * srr - sr * sr)
             - 2.0 * (n * lr.astype(np.float64) - sl[:, None] * sr))
    return np.maximum(n_ssd, 0.0) / n


@jit.kernel
def _zero_mean_ssd_kernel(flat_l: Any, flat_r: Any, start_l: Any, start_r: Any, stride: Any,
                          k: int, cost: Any) -> None:
    """:func:`_zero_mean_ssd` of windows read straight from the pyramids' flat buffers: match
    ``i``'s left ``k x k`` window starts at ``start_l[i]``, its right strip (``k`` rows of ``k +
    n_off - 1``) at ``start_r[i]``, rows ``stride[i]`` apart; ``cost`` ``(s, n_off)`` is filled.
    The sums are exact integers and are combined by the same float64 expression: the same
    costs to the last bit."""
    n_off = cost.shape[1]
    width = k + n_off - 1
    n = float(k * k)
    col = np.empty(width, np.int64)
    col2 = np.empty(width, np.int64)
    lr = np.empty(n_off, np.int64)
    for i in range(cost.shape[0]):
        sl = np.int64(0)
        sll = np.int64(0)
        col[:] = 0
        col2[:] = 0
        lr[:] = 0
        for r in range(k):
            left_row = flat_l[start_l[i] + r * stride[i]:start_l[i] + r * stride[i] + k]
            right_row = flat_r[start_r[i] + r * stride[i]:start_r[i] + r * stride[i] + width]
            for x in range(width):
                v = np.int64(right_row[x])
                col[x] += v
                col2[x] += v * v
            for c in range(k):
                lv = np.int64(left_row[c])
                sl += lv
                sll += lv * lv
                for o in range(n_off):
                    lr[o] += lv * np.int64(right_row[o + c])
        fsl = float(sl)
        left_term = n * float(sll) - fsl * fsl
        for o in range(n_off):
            sr = np.int64(0)
            srr = np.int64(0)
            for c in range(k):
                sr += col[o + c]
                srr += col2[o + c]
            fsr = float(sr)
            n_ssd = (left_term + (n * float(srr) - fsr * fsr)
                     - 2.0 * (n * float(lr[o]) - fsl * fsr))
            cost[i, o] = max(n_ssd, 0.0) / n


def warm_up() -> None:
    """Load (or compile) the window-cost kernel now: a process that starts workers does it
    first, so that they load it from numba's cache instead of all compiling it at once."""
    if jit.AVAILABLE:
        flat = np.zeros(64 * 64, np.uint8)
        one = np.zeros(1, np.int64)
        _zero_mean_ssd_kernel(flat, flat, one, one, one + 64, 11, np.empty((1, 11)))


def _rows(flat: NDArray[np.uint8], width: int) -> NDArray[np.uint8]:
    """Read-only ``(len(flat) - width + 1, width)`` view: row ``i`` is ``flat[i : i + width]``."""
    return as_strided(flat, (flat.size - width + 1, width), (flat.strides[0],) * 2,
                      writeable=False)
