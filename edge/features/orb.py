"""Grid-bucketed pyramid ORB extractor (in the spirit of ORB-SLAM2's ``ORBextractor``).

Per image:

1. an 8-level pyramid, scale 1.2 (:mod:`edge.features.pyramid`);
2. per level, FAST corners (non-max suppressed) over the level's interior (at least ``EDGE_PX``
   = 19 px from the border, so the descriptor patch fits) by ORB-SLAM2's rule: the high
   threshold (20) everywhere, the low one (7) only in ~30 px cells where the high one found
   nothing. Run as FAST(20) over the level, then FAST(7) over padded rectangles of empty cells,
   or, where that was slower on the last images (mostly empty cells), as one FAST(7) pass whose
   weak corners in occupied cells are dropped (same corners: FAST's score does not depend on
   the threshold). Weak corners around strong ones (edges, sensor noise) then cost nothing: on
   a contrasted noisy texture at 1280x720 this halves the extraction. Optionally the low
   threshold is raised above the level's measured sensor noise (``OrbConfig.noise_floor``; the
   stereo front end's right image);
3. per level, a quota of keypoints (a geometric series over levels, as ORB-SLAM2 does) spread over
   the cells, round-robin, strongest first (:func:`edge.features.grid.spread_over_grid_groups`,
   all levels in one pass); what a level cannot fill passes on to the next one, so a fine texture
   that has no corners at full resolution still yields the target count;
4. orientation by intensity centroid over a disc of radius 15 on the level image (a compiled
   kernel, :mod:`edge.features.orientation`);
5. rBRIEF descriptors of the level blurred by a 7x7 Gaussian (sigma 2), as ORB-SLAM2 does:
   :mod:`edge.features.rbrief`'s compiled kernel, bit for bit OpenCV's ``cv2.ORB.compute``
   (which is used where numba is not installed, or with ``OrbConfig(compiled=False)``).

Cost per 752x480 image (one core, ~1200 keypoints): the FAST scans, OpenCV's blur + descriptors
and the pyramid are most of it; the Python around them is a fixed handful of calls per level.
``python -m bench.frontend_speed`` measures it.

Coordinates are returned in level 0 with the exact pyramid mapping (see ``pyramid.py``).
OpenCV releases the GIL in FAST, resize and compute, so two extractors (left and right images) can
run in two threads; see :mod:`edge.features.frontend`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import chain

import cv2
import numpy as np
from numpy.typing import NDArray

from edge import jit
from edge.features import fast, orientation, rbrief
from edge.features.grid import CellGrid, spread_over_grid_groups
from edge.features.grid import warm_up as warm_up_grid
from edge.features.noise import noise_sigma
from edge.features.orientation import HALF_PATCH, intensity_centroid_angle
from edge.features.pyramid import ImagePyramid, build_pyramid
from edge.features.types import DESCRIPTOR_BYTES, N_LEVELS, SCALE_FACTOR, Keypoints
from edge.mask.filter import dynamic_at
from edge.types import BoolMask, GrayImage

#: A mask that may still be being computed: called once, when the extractor needs it.
LazyMask = Callable[[], BoolMask | None]

log = logging.getLogger(__name__)

#: Minimum distance (pixels of a level) between a keypoint and that level's border.
EDGE_PX = 19
#: FAST keeps this many pixels off the edge of the image it is given.
_FAST_BORDER = 3
#: Padding (pixels) of a low-threshold rectangle around its cells: a corner and its 8
#: non-max-suppression neighbours must be tested as in one pass (3 + 1, and 1 for rounding).
_SPAN_PAD = 5
#: Runs of empty cells at most this many cells apart share one low-threshold FAST call.
_SPAN_GAP = 3
#: A level whose last image had at least this share of empty cells runs FAST once, at the low
#: threshold (the second pass would cover most of the level again).
_ONE_PASS_EMPTY = 0.5
#: Weight of the newest image in a level's running FAST time per way.
_COST_SMOOTHING = 0.2
#: Every this many images a level tries the way it does not use (its time may have changed).
_RETRY_EVERY = 16
#: Every this many images the levels' noise is measured again (FAST's low thresholds).
_NOISE_EVERY = 16
#: Reference image area for the default keypoint count.
REFERENCE_SIZE = (752, 480)
#: Keypoints wanted at the reference size (ORB-SLAM2 uses 1200 on EuRoC's 752x480; scaled by area
#: this gives about 3000 at 1280x720, the paper's setting).
REFERENCE_FEATURES = 1200


def warm_up() -> None:
    """Import numba and load (or compile) the extractor's kernels now: an extractor before its
    first image; a process that starts front-end workers, first, so that they load them from
    numba's cache instead of all compiling them at once."""
    rbrief.warm_up()
    fast.warm_up()
    orientation.warm_up()
    warm_up_grid()


def features_for_size(
    width: int, height: int, at_reference: int = REFERENCE_FEATURES
) -> int:
    """Keypoint target for a ``width x height`` image: ``at_reference`` scaled by image area."""
    ref_area = REFERENCE_SIZE[0] * REFERENCE_SIZE[1]
    return max(1, round(at_reference * width * height / ref_area))


def level_quotas(n_features: int, n_levels: int, scale_factor: float) -> NDArray[np.int64]:
    """Keypoints wanted per level: ``n_features`` split as a geometric series of ratio ``1/scale``.

    Level 0 gets ``n * (1 - f) / (1 - f**n_levels)`` with ``f = 1/scale_factor``, each next level
    ``f`` times the previous, rounded; the last level takes what rounding left. Returns
    ``(n_levels,)`` int64 summing to ``n_features``.
    """
    f = 1.0 / scale_factor
    first = n_features * (1.0 - f) / (1.0 - f**n_levels)
    quotas = np.round(first * f ** np.arange(n_levels)).astype(np.int64)
    quotas[-1] = max(0, n_features - int(quotas[:-1].sum()))
    return quotas


@dataclass
class ExtractStats:
    """What the last :meth:`OrbExtractor.extract` did: FAST corners over all levels (at the
    high threshold; at the low one, kept in cells without a strong corner) and the CPU
    milliseconds of the calling thread (``time.thread_time``) per stage."""

    strong: int = 0
    weak: int = 0
    pyramid_ms: float = 0.0
    detect_ms: float = 0.0
    select_ms: float = 0.0
    orient_ms: float = 0.0
    describe_ms: float = 0.0

    @property
    def candidates(self) -> int:
        return self.strong + self.weak

    @property
    def total_ms(self) -> float:
        return (self.pyramid_ms + self.detect_ms + self.select_ms + self.orient_ms
                + self.describe_ms)


@dataclass(frozen=True)
class OrbConfig:
    """Extractor settings. ``n_features`` None means :func:`features_for_size` of the image."""

    n_features: int | None = None
    scale_factor: float = SCALE_FACTOR
    n_levels: int = N_LEVELS
    fast_high: int = 20
    fast_low: int = 7
    #: When set, FAST's low threshold on a level is at least this many times the noise sigma
    #: measured on it (:mod:`edge.features.noise`), at most ``fast_high``: on a clean image it
    #: stays ``fast_low`` (ORB-SLAM2's 7), on a camera-like one its noise corners are not
    #: taken. None (the default): always ``fast_low``. The stereo front end sets it for the
    #: right image only (:mod:`edge.features.frontend`).
    noise_floor: float | None = None
    cell_px: float = 30.0
    #: descriptors by :mod:`edge.features.rbrief`'s compiled kernel when numba is installed
    #: (the same output as OpenCV's ``ORB.compute``, under half its cost)
    compiled: bool = True


class OrbExtractor:
    """Detects grid-spread ORB keypoints on one image at a time.

    Not safe to share between threads (it owns OpenCV detector objects); use one per thread and
    per image stream.
    """

    def __init__(self, config: OrbConfig | None = None) -> None:
        self.config = config or OrbConfig()
        c = self.config
        if c.fast_low > c.fast_high:
            raise ValueError("OrbConfig: fast_low must not exceed fast_high")
        self._fast_high = cv2.FastFeatureDetector.create(c.fast_high, True)
        self._fast: dict[int, cv2.FastFeatureDetector] = {c.fast_high: self._fast_high}
        #: FAST's low threshold per level (:attr:`OrbConfig.noise_floor`), set on the first
        #: image and again every :data:`_NOISE_EVERY` images.
        self.low_thresholds: list[int] = []
        #: Candidates and stage times of the last :meth:`extract` (benchmarks, tests).
        self.stats = ExtractStats()
        #: Per level, the share of empty cells on the last image (chooses how to run FAST
        #: until both ways have been timed) and the running CPU ms of each way (one pass?).
        self._empty_share: dict[int, float] = {}
        self._pass_ms: dict[tuple[int, bool], float] = {}
        self._images = 0
        self._orb = cv2.ORB.create(
            nfeatures=1, scaleFactor=c.scale_factor, nlevels=1, edgeThreshold=EDGE_PX,
            firstLevel=0, WTA_K=2, patchSize=2 * HALF_PATCH + 1,
        )
        if c.compiled:
            warm_up()  # numba's import and the kernels' load, before the first image

    def extract(
        self, image: GrayImage, exclude: BoolMask | LazyMask | None = None
    ) -> tuple[Keypoints, ImagePyramid]:
        """Keypoints of ``image`` (uint8 ``(h, w)``) and the pyramid they were found on.

        ``exclude`` (bool ``(h, w)``, True = do not use) removes candidates on those pixels
        *before* the per-level quotas are filled, so the target count is met from the rest.
        It may be a callable returning the mask (or ``None``): it is called once the pyramid and
        the FAST candidates exist, so a mask computed in another thread meanwhile (the mask
        network) costs only what is left of it. Keypoints come sorted by octave. Their
        ``response`` is the FAST score.
        """
        c = self.config
        h, w = image.shape
        st = self.stats = ExtractStats()
        t0 = time.thread_time()
        pyramid = build_pyramid(image, c.n_levels, c.scale_factor)
        n_total = c.n_features if c.n_features is not None else features_for_size(w, h)
        quotas = level_quotas(n_total, c.n_levels, c.scale_factor)
        t1 = time.thread_time()
        cand = self._candidates(pyramid)
        t2 = time.thread_time()
        st.pyramid_ms, st.detect_ms = (t1 - t0) * 1e3, (t2 - t1) * 1e3
        if callable(exclude):
            exclude = exclude()  # waiting for another thread: no CPU time of this one
        if exclude is not None and exclude.shape != image.shape:
            raise ValueError(f"exclude mask {exclude.shape} does not match image {image.shape}")
        if cand is None:
            return Keypoints.empty(), pyramid
        cv_kps, xy, resp, level, cell = cand
        keep: NDArray[np.intp] | None = None
        if exclude is not None:
            xy0 = _to_level0(pyramid, xy, level)
            keep = np.flatnonzero(~dynamic_at(xy0, exclude))
            xy, resp, level, cell = xy[keep], resp[keep], level[keep], cell[keep]
        wants = _wants_with_carry(quotas, np.bincount(level, minlength=c.n_levels))
        chosen = spread_over_grid_groups(cell, level, resp, wants)
        if chosen.size == 0:
            st.select_ms = (time.thread_time() - t2) * 1e3
            return Keypoints.empty(), pyramid
        src = chosen if keep is None else keep[chosen]
        xy, resp, level = xy[chosen], resp[chosen], level[chosen]
        st.select_ms = (time.thread_time() - t2) * 1e3
        return self._describe(pyramid, cv_kps, src, xy, resp, level), pyramid

    def _candidates(
        self, pyramid: ImagePyramid
    ) -> tuple[list[cv2.KeyPoint], NDArray[np.float32], NDArray[np.float32],
               NDArray[np.int64], NDArray[np.int64]] | None:
        """FAST corners of all levels: strong ones everywhere, weak ones in cells without one.

        The result is, per level, exactly "FAST at the low threshold over the interior, its
        corners scoring below the high threshold kept only in cells without a strong one", in
        FAST's raster order. Two ways give it (:meth:`_level_candidates`); each level takes the
        one that was cheaper for it on the previous image (mostly empty cells: one pass).

        Returns ``None`` when there is none, else the OpenCV keypoints (positions relative to the
        rectangle they were found in: do not use them; an empty list when the descriptors are
        the compiled ones, which do not need them), their level positions ``(n, 2)`` float32,
        FAST scores ``(n,)`` float32, level ``(n,)`` int64 and cell ``(n,)`` int64 (numbered
        across levels, level by level).
        """
        c = self.config
        self.stats.strong = self.stats.weak = 0
        self._images += 1
        if self._images % _NOISE_EVERY == 1 or len(self.low_thresholds) != len(pyramid.levels):
            self.low_thresholds = self._low_thresholds(pyramid)
        kps: list[cv2.KeyPoint] = []
        parts: list[tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.int64]]] = []
        levels: list[NDArray[np.int64]] = []
        n_cells = 0
        for lvl, img in enumerate(pyramid.levels):
            lh, lw = img.shape
            if lh <= 2 * EDGE_PX + 1 or lw <= 2 * EDGE_PX + 1:
                continue
            grid = CellGrid.covering(EDGE_PX, EDGE_PX, lw - 2 * EDGE_PX, lh - 2 * EDGE_PX,
                                     c.cell_px)
            found, xy, resp, cell = self._level_candidates(lvl, img, grid)
            if len(xy):
                kps.extend(found)
                parts.append((xy, resp, cell + n_cells))
                levels.append(np.full(len(xy), lvl, dtype=np.int64))
            n_cells += grid.rows * grid.cols
        if not parts:
            return None
        xy_all, resp_all, cell_all = (np.concatenate(p) for p in zip(*parts, strict=True))
        return kps, xy_all, resp_all, np.concatenate(levels), cell_all

    def _level_candidates(
        self, lvl: int, img: GrayImage, grid: CellGrid
    ) -> tuple[list[cv2.KeyPoint], NDArray[np.float32], NDArray[np.float32],
               NDArray[np.int64]]:
        """Candidates of one level: keypoints (only for OpenCV's descriptors, else empty),
        positions, scores, cells (of ``grid``).

        * one pass: FAST at the low threshold over the interior; the cells holding a corner
          scoring at least the high threshold (exactly FAST(high)'s corners: a corner's score
          does not depend on the threshold and only a stronger one suppresses it) are occupied,
          and their weak corners dropped;
        * two passes (ORB-SLAM2's rule): FAST at the high threshold over the interior, then at
          the low one only over the empty cells, a few padded rectangles per row of cells
          (:func:`_empty_cell_spans`), so every corner and its non-max-suppression neighbours
          see the pixels they see in one pass. Weak corners in occupied cells (edges, noise
          around strong corners) then cost nothing.

        The two give the same corners, so the choice is only about cost: a level takes the way
        whose running CPU time (:data:`_COST_SMOOTHING`) is lower, the other one every
        :data:`_RETRY_EVERY` images to keep its time current; until both were timed, one pass
        when the last image had empty cells over :data:`_ONE_PASS_EMPTY` of the level or more.
        """
        c = self.config
        lh, lw = img.shape
        o = EDGE_PX - _FAST_BORDER
        n_grid = grid.rows * grid.cols
        st = self.stats
        one_pass = self._choose_one_pass(lvl)
        t0 = time.thread_time()
        if one_pass:
            found: Sequence[cv2.KeyPoint] = self._fast_low(lvl).detect(
                img[o : lh - o, o : lw - o])
            xy = _points(found, o, o)
            resp = self._scores(img, found, xy)
            cell = grid.cell_of(xy)
            strong = resp >= c.fast_high
            occupied = np.zeros(n_grid, dtype=bool)
            occupied[cell[strong]] = True
            use = np.flatnonzero(strong | ~occupied[cell])
            st.strong += int(strong.sum())
            st.weak += use.size - int(strong.sum())
            if use.size < len(found):
                if self._keep_objects:
                    found = [found[i] for i in use.tolist()]
                xy, resp, cell = xy[use], resp[use], cell[use]
        else:
            found = self._fast_high.detect(img[o : lh - o, o : lw - o])
            xy = _points(found, o, o)
            resp = self._scores(img, found, xy)
            cell = grid.cell_of(xy)
            occupied = np.zeros(n_grid, dtype=bool)
            occupied[cell] = True
            st.strong += len(found)
            spans = _empty_cell_spans(grid, occupied, (o, o, lw - o, lh - o))
            weak_lists, span_of = [], []
            for i, (x0, y0, x1, y1) in enumerate(spans.rects.tolist()):
                weak = self._fast_low(lvl).detect(img[y0:y1, x0:x1])
                if weak:
                    weak_lists.append(weak)
                    span_of.append(np.full(len(weak), i, dtype=np.intp))
            if weak_lists:
                weak_all = list(chain.from_iterable(weak_lists))
                span = np.concatenate(span_of)
                wxy = _points(weak_all, 0, 0)
                wxy += spans.rects[span, :2].astype(np.float32)
                wcell = grid.cell_of(wxy)
                # Only the span's own empty cells: the padding reaches into cells that are
                # occupied (their corners are the strong ones) or belong to another span.
                take = np.flatnonzero(~occupied[wcell] & (wcell >= spans.first[span])
                                      & (wcell < spans.last[span]))
                if take.size:
                    taken = ([weak_all[i] for i in take.tolist()] if self._keep_objects
                             else [])
                    xy = np.concatenate((xy, wxy[take]))
                    cell = np.concatenate((cell, wcell[take]))
                    resp = np.concatenate((resp, self._scores(img, taken, wxy[take])))
                    st.weak += take.size
                    # FAST's own order (rows, then columns), as one pass over the level gives.
                    raster = np.lexsort((xy[:, 0], xy[:, 1]))
                    xy, cell, resp = xy[raster], cell[raster], resp[raster]
                    if self._keep_objects:
                        both = [*found, *taken]
                        found = [both[i] for i in raster.tolist()]
        self._empty_share[lvl] = 1.0 - float(occupied.mean())
        ms = (time.thread_time() - t0) * 1e3
        last = self._pass_ms.get((lvl, one_pass))
        self._pass_ms[lvl, one_pass] = ms if last is None else (
            last + _COST_SMOOTHING * (ms - last))
        return (list(found) if self._keep_objects else []), xy, resp, cell

    @property
    def _keep_objects(self) -> bool:
        """OpenCV's keypoint objects are needed only by OpenCV's descriptors: with the compiled
        ones, candidates are carried as arrays alone (no list of objects to filter and sort)."""
        return not (self.config.compiled and jit.AVAILABLE)

    def _scores(self, img: GrayImage, found: Sequence[cv2.KeyPoint],
                xy: NDArray[np.float32]) -> NDArray[np.float32]:
        """FAST scores of corners ``found`` at level positions ``xy`` of ``img``: computed from
        the image when compiled (:mod:`edge.features.fast`, the same numbers), else read from
        the objects."""
        if self._keep_objects:
            return _responses(found)
        return fast.corner_scores(img, xy)

    def _low_thresholds(self, pyramid: ImagePyramid) -> list[int]:
        """FAST's low threshold per level (see :attr:`OrbConfig.noise_floor`). White noise
        only shrinks from a level to the next (each is a smoothed resampling of the one
        before), so the levels are measured finest first until one needs no raise."""
        c = self.config
        out = [c.fast_low] * len(pyramid.levels)
        if c.noise_floor is None:
            return out
        for lvl, img in enumerate(pyramid.levels):
            floor = round(c.noise_floor * noise_sigma(img))
            if floor <= c.fast_low:
                break
            out[lvl] = int(min(c.fast_high, floor))
        return out

    def _fast_low(self, lvl: int) -> cv2.FastFeatureDetector:
        """The low-threshold FAST detector of level ``lvl`` (one per threshold in use)."""
        t = self.low_thresholds[lvl]
        det = self._fast.get(t)
        if det is None:
            det = self._fast[t] = cv2.FastFeatureDetector.create(t, True)
        return det

    def _choose_one_pass(self, lvl: int) -> bool:
        """Whether level ``lvl`` of this image runs FAST once (see :meth:`_level_candidates`):
        always when its two thresholds are one (no weak corners: one pass is all of it)."""
        if self.low_thresholds[lvl] >= self.config.fast_high:
            return True
        one, two = self._pass_ms.get((lvl, True)), self._pass_ms.get((lvl, False))
        if one is None or two is None:
            if (one is None) != (two is None) and self._images % _RETRY_EVERY == 0:
                return one is None  # time the way not tried yet
            return self._empty_share.get(lvl, 0.0) >= _ONE_PASS_EMPTY
        cheaper = one <= two
        return not cheaper if self._images % _RETRY_EVERY == 0 else cheaper

    def _describe(
        self,
        pyramid: ImagePyramid,
        candidates: list[cv2.KeyPoint],
        chosen: NDArray[np.intp],
        xy: NDArray[np.float32],
        resp: NDArray[np.float32],
        level: NDArray[np.int64],
    ) -> Keypoints:
        """Orientation and descriptors of ``candidates[chosen]`` (grouped by level, ascending),
        at ``xy`` on their ``level``."""
        t0 = time.thread_time()
        xi = np.rint(xy[:, 0]).astype(np.intp)
        yi = np.rint(xy[:, 1]).astype(np.intp)
        bounds = np.searchsorted(level, np.arange(self.config.n_levels + 1))
        angle = np.empty(len(chosen), dtype=np.float32)
        compiled = self.config.compiled and jit.AVAILABLE
        for lvl in np.unique(level).tolist():
            a, b = int(bounds[lvl]), int(bounds[lvl + 1])
            angle[a:b] = intensity_centroid_angle(pyramid.levels[lvl], xi[a:b], yi[a:b])
        t1 = time.thread_time()
        self.stats.orient_ms = (t1 - t0) * 1e3
        if compiled:
            desc = np.empty((len(chosen), DESCRIPTOR_BYTES), np.uint8)
            for lvl in np.unique(level).tolist():
                a, b = int(bounds[lvl]), int(bounds[lvl + 1])
                desc[a:b] = rbrief.rbrief(rbrief.descriptor_blur(pyramid.levels[lvl]),
                                          xy[a:b], angle[a:b])
            self.stats.describe_ms = (time.thread_time() - t1) * 1e3
            return Keypoints(xy=_to_level0(pyramid, xy, level), octave=level.astype(np.int32),
                             angle=angle, response=resp, descriptors=desc)
        # Reuse FAST's keypoint objects (octave 0 already): cheaper than building new ones.
        selected = [candidates[i] for i in chosen.tolist()]
        for k, x, y, ang in zip(selected, xy[:, 0].tolist(), xy[:, 1].tolist(),
                                angle.tolist(), strict=True):
            k.pt = (x, y)
            k.angle = ang
        parts: list[NDArray[np.uint8]] = []
        kept: list[NDArray[np.intp]] = []
        for lvl in np.unique(level).tolist():
            a, b = int(bounds[lvl]), int(bounds[lvl + 1])
            out_kps, desc = self._orb.compute(pyramid.levels[lvl], selected[a:b])
            if desc is None or len(out_kps) == 0:
                continue
            idx = np.arange(a, b)
            if len(out_kps) != b - a:  # not expected (all are EDGE_PX inside): realign
                idx = a + _same_positions(out_kps, xy[a:b])
                log.debug("level %d: ORB dropped %d keypoints", lvl, b - a - idx.size)
            parts.append(np.asarray(desc, dtype=np.uint8).reshape(-1, DESCRIPTOR_BYTES))
            kept.append(idx)
        self.stats.describe_ms = (time.thread_time() - t1) * 1e3
        if not parts:
            return Keypoints.empty()
        sel = np.concatenate(kept)
        if sel.size == len(selected):
            sel_xy, sel_level, sel_angle, sel_resp = xy, level, angle, resp
        else:
            sel_xy, sel_level, sel_angle, sel_resp = xy[sel], level[sel], angle[sel], resp[sel]
        return Keypoints(
            xy=_to_level0(pyramid, sel_xy, sel_level),
            octave=sel_level.astype(np.int32),
            angle=sel_angle,
            response=sel_resp,
            descriptors=np.concatenate(parts),
        )


@dataclass(frozen=True)
class _Spans:
    """Rectangles over empty cells: ``rects`` ``(n, 4)`` int64 ``x0, y0, x1, y1`` (pixels,
    ``[x0, x1) x [y0, y1)``) and the cell numbers ``first <= cell < last`` ``(n,)`` of each."""

    rects: NDArray[np.int64]
    first: NDArray[np.int64]
    last: NDArray[np.int64]


def _empty_cell_spans(
    grid: CellGrid, occupied: NDArray[np.bool_], bounds: tuple[int, int, int, int]
) -> _Spans:
    """Rectangles that cover the grid's empty cells, a few per row of cells.

    Per row, the runs of empty cells, runs at most :data:`_SPAN_GAP` cells apart merged (fewer
    FAST calls for a little more area). Each rectangle is the span's cells plus
    :data:`_SPAN_PAD` pixels, clipped to ``bounds`` (the ``(x0, y0, x1, y1)`` FAST would be run
    on in one pass); a span ending at the grid's last column or row reaches the bound.
    """
    bx0, by0, bx1, by1 = bounds
    rows, cols = grid.rows, grid.cols
    empty = np.zeros((rows, cols + 2), dtype=np.int8)
    empty[:, 1:-1] = ~occupied.reshape(rows, cols)
    step = np.diff(empty, axis=1)  # +1 where a run starts, -1 one past its end
    r_start, c_start = np.nonzero(step == 1)
    _, c_end = np.nonzero(step == -1)  # same row-major order: one end per start
    if r_start.size == 0:
        none = np.zeros(0, np.int64)
        return _Spans(np.zeros((0, 4), np.int64), none, none)
    # Merge a run into the previous one of its row when the gap is small.
    joins = np.zeros(r_start.size, dtype=bool)
    joins[1:] = (r_start[1:] == r_start[:-1]) & (c_start[1:] - c_end[:-1] <= _SPAN_GAP)
    head = np.flatnonzero(~joins)
    tail = np.append(head[1:], r_start.size) - 1
    row, c0, c1 = r_start[head], c_start[head], c_end[tail]
    x0 = np.maximum(bx0, np.floor(grid.origin_x + c0 * grid.cell_w).astype(np.int64) - _SPAN_PAD)
    x1 = np.where(c1 == cols, bx1, np.minimum(
        bx1, np.ceil(grid.origin_x + c1 * grid.cell_w).astype(np.int64) + _SPAN_PAD))
    y0 = np.maximum(by0, np.floor(grid.origin_y + row * grid.cell_h).astype(np.int64)
                    - _SPAN_PAD)
    y1 = np.where(row == rows - 1, by1, np.minimum(
        by1, np.ceil(grid.origin_y + (row + 1) * grid.cell_h).astype(np.int64) + _SPAN_PAD))
    rects = np.stack([x0, y0, x1, y1], axis=1).astype(np.int64)
    return _Spans(rects, (row * cols + c0).astype(np.int64), (row * cols + c1).astype(np.int64))


def _wants_with_carry(
    quotas: NDArray[np.int64], available: NDArray[np.int64]
) -> NDArray[np.int64]:
    """Keypoints to take per level: its quota plus what the finer levels could not fill."""
    wants = np.zeros_like(quotas)
    carry = 0
    for lvl in range(quotas.shape[0]):
        want = int(quotas[lvl]) + carry
        wants[lvl] = want
        carry = want - min(want, int(available[lvl]))
    return wants


def _to_level0(
    pyramid: ImagePyramid, xy: NDArray[np.float32], level: NDArray[np.int64]
) -> NDArray[np.float32]:
    """Level positions ``(n, 2)`` of points on levels ``(n,)`` mapped to level 0 (float32)."""
    out = np.empty(xy.shape, dtype=np.float32)
    out[:, 0] = (xy[:, 0] + 0.5) * pyramid.scale_x[level] - 0.5
    out[:, 1] = (xy[:, 1] + 0.5) * pyramid.scale_y[level] - 0.5
    return out


def _responses(kps: Sequence[cv2.KeyPoint]) -> NDArray[np.float32]:
    """``(n,)`` float32 FAST scores of OpenCV keypoints."""
    return np.fromiter((k.response for k in kps), np.float32, len(kps))


def _same_positions(kps: Sequence[cv2.KeyPoint], xy: NDArray[np.float32]) -> NDArray[np.intp]:
    """Indices into ``xy`` (integer-valued positions) of the keypoints OpenCV kept."""
    out = np.rint(np.asarray(cv2.KeyPoint.convert(kps), np.float64).reshape(-1, 2))
    key_out = out[:, 1] * 1e5 + out[:, 0]
    key_in = np.rint(xy[:, 1].astype(np.float64)) * 1e5 + np.rint(xy[:, 0])
    return np.flatnonzero(np.isin(key_in, key_out))


def _points(kps: Sequence[cv2.KeyPoint], dx: int, dy: int) -> NDArray[np.float32]:
    """``(n, 2)`` float32 positions of OpenCV keypoints, shifted by ``(dx, dy)``."""
    if not kps:
        return np.zeros((0, 2), np.float32)
    xy = np.asarray(cv2.KeyPoint.convert(kps), dtype=np.float32).reshape(-1, 2)
    xy[:, 0] += dx
    xy[:, 1] += dy
    return xy

