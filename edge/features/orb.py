"""Grid-bucketed pyramid ORB extractor (in the spirit of ORB-SLAM2's ``ORBextractor``).

Per image:

1. an 8-level pyramid, scale 1.2 (:mod:`edge.features.pyramid`);
2. per level, ``cv2.FAST`` (non-max suppressed) at the high threshold (20) over the level's
   interior (at least ``EDGE_PX`` = 19 px from the border, so the descriptor patch fits), then at
   the low threshold (7) only in the ~30 px cells where nothing was found (ORB-SLAM2's fallback:
   one call per horizontal run of empty cells, or one call over the whole level when there are
   many runs, keeping only what falls in empty cells);
3. per level, a quota of keypoints (a geometric series over levels, as ORB-SLAM2 does) spread over
   the cells, round-robin, strongest first (:func:`edge.features.grid.spread_over_grid`); what a
   level cannot fill passes on to the next one, so a fine texture that has no corners at full
   resolution still yields the target count;
4. orientation by intensity centroid over a disc of radius 15 on the level image (vectorised);
5. rBRIEF descriptors by OpenCV's ORB (``cv2.ORB.compute``) on the level image, which OpenCV blurs
   with a 7x7 Gaussian (sigma 2), as ORB-SLAM2 does.

Coordinates are returned in level 0 with the exact pyramid mapping (see ``pyramid.py``).
OpenCV releases the GIL in FAST, resize and compute, so two extractors (left and right images) can
run in two threads; see :mod:`edge.features.stereo_extract`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.features.grid import CellGrid, empty_cell_runs, spread_over_grid
from edge.features.orientation import HALF_PATCH, intensity_centroid_angle
from edge.features.pyramid import ImagePyramid, build_pyramid
from edge.features.types import DESCRIPTOR_BYTES, N_LEVELS, SCALE_FACTOR, Keypoints
from edge.mask.filter import dynamic_at
from edge.types import BoolMask, GrayImage

log = logging.getLogger(__name__)

#: Minimum distance (pixels of a level) between a keypoint and that level's border.
EDGE_PX = 19
#: Reference image area for the default keypoint count.
REFERENCE_SIZE = (752, 480)
#: Keypoints wanted at the reference size (ORB-SLAM2 uses 1200 on EuRoC's 752x480; scaled by area
#: this gives about 3000 at 1280x720, the paper's setting).
REFERENCE_FEATURES = 1200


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


@dataclass(frozen=True)
class OrbConfig:
    """Extractor settings. ``n_features`` None means :func:`features_for_size` of the image."""

    n_features: int | None = None
    scale_factor: float = SCALE_FACTOR
    n_levels: int = N_LEVELS
    fast_high: int = 20
    fast_low: int = 7
    cell_px: float = 30.0


class OrbExtractor:
    """Detects grid-spread ORB keypoints on one image at a time.

    Not safe to share between threads (it owns OpenCV detector objects and remembers, per level,
    which FAST strategy suited the previous image); use one per thread and per image stream.
    """

    def __init__(self, config: OrbConfig | None = None) -> None:
        self.config = config or OrbConfig()
        c = self.config
        if c.fast_low > c.fast_high:
            raise ValueError("OrbConfig: fast_low must not exceed fast_high")
        self._fast_high = cv2.FastFeatureDetector.create(c.fast_high, True)
        self._fast_low = cv2.FastFeatureDetector.create(c.fast_low, True)
        self._orb = cv2.ORB.create(
            nfeatures=1, scaleFactor=c.scale_factor, nlevels=1, edgeThreshold=EDGE_PX,
            firstLevel=0, WTA_K=2, patchSize=2 * HALF_PATCH + 1,
        )
        self._many_gaps: dict[int, bool] = {}  # per level, from the previous image

    def extract(
        self, image: GrayImage, exclude: BoolMask | None = None
    ) -> tuple[Keypoints, ImagePyramid]:
        """Keypoints of ``image`` (uint8 ``(h, w)``) and the pyramid they were found on.

        ``exclude`` (bool ``(h, w)``, True = do not use) removes candidates on those pixels
        *before* the per-level quotas are filled, so the target count is met from the rest.
        Keypoints come sorted by octave. Their ``response`` is the FAST score.
        """
        c = self.config
        h, w = image.shape
        if exclude is not None and exclude.shape != image.shape:
            raise ValueError(f"exclude mask {exclude.shape} does not match image {image.shape}")
        pyramid = build_pyramid(image, c.n_levels, c.scale_factor)
        n_total = c.n_features if c.n_features is not None else features_for_size(w, h)
        quotas = level_quotas(n_total, c.n_levels, c.scale_factor)
        parts: list[Keypoints] = []
        carry = 0  # what a level could not fill passes on to the next (coarser) one
        for level, img in enumerate(pyramid.levels):
            want = int(quotas[level]) + carry
            kp = self._extract_level(pyramid, level, img, want, exclude)
            carry = want - len(kp)
            if len(kp):
                parts.append(kp)
        if not parts:
            return Keypoints.empty(), pyramid
        return _concat(parts), pyramid

    def _extract_level(
        self,
        pyramid: ImagePyramid,
        level: int,
        img: GrayImage,
        quota: int,
        exclude: BoolMask | None,
    ) -> Keypoints:
        c = self.config
        lh, lw = img.shape
        if quota <= 0 or lh <= 2 * EDGE_PX + 1 or lw <= 2 * EDGE_PX + 1:
            return Keypoints.empty()
        grid = CellGrid.covering(EDGE_PX, EDGE_PX, lw - 2 * EDGE_PX, lh - 2 * EDGE_PX, c.cell_px)
        cv_kps, xy, resp = self._candidates(img, level, grid)
        if not cv_kps:
            return Keypoints.empty()
        keep = np.arange(len(cv_kps))
        if exclude is not None:
            keep = np.flatnonzero(~dynamic_at(pyramid.to_level0(xy, level), exclude))
            xy, resp = xy[keep], resp[keep]
        chosen = spread_over_grid(grid.cell_of(xy), resp, quota)
        xy, resp = xy[chosen], resp[chosen]
        angle = intensity_centroid_angle(
            img, np.rint(xy[:, 0]).astype(np.intp), np.rint(xy[:, 1]).astype(np.intp)
        )
        # Reuse FAST's keypoint objects (octave 0 already): cheaper than building new ones.
        selected = [cv_kps[i] for i in keep[chosen].tolist()]
        for k, x, y, a in zip(
            selected, xy[:, 0].tolist(), xy[:, 1].tolist(), angle.tolist(), strict=True
        ):
            k.pt = (x, y)
            k.angle = a
        out_kps, desc = self._orb.compute(img, selected)
        if desc is None or len(out_kps) == 0:
            return Keypoints.empty()
        if len(out_kps) != len(selected):  # not expected (all are EDGE_PX inside): realign
            kept = _same_positions(out_kps, xy)
            log.debug("level %d: ORB dropped %d keypoints", level, len(selected) - len(kept))
            xy, resp, angle = xy[kept], resp[kept], angle[kept]
        return Keypoints(
            xy=pyramid.to_level0(xy, level),
            octave=np.full(len(xy), level, np.int32),
            angle=angle,
            response=resp,
            descriptors=np.ascontiguousarray(desc, dtype=np.uint8).reshape(-1, DESCRIPTOR_BYTES),
        )

    def _candidates(
        self, img: GrayImage, level: int, grid: CellGrid
    ) -> tuple[list[cv2.KeyPoint], NDArray[np.float32], NDArray[np.float32]]:
        """FAST corners of one level: high threshold everywhere, low one in cells left empty.

        Two ways to the same candidates, chosen per level from the previous image (frames of
        a stream look alike): when few cells lack a strong corner, FAST at the high threshold
        over the level plus FAST at the low one per run of empty cells; when many do, a single
        low-threshold pass whose weak corners are kept only in cells without a strong one.

        Returns the OpenCV keypoints (positions relative to the ROI they were found in; do not
        use them), their level positions ``(n, 2)`` float32 and FAST scores ``(n,)`` float32.
        """
        lh, lw = img.shape
        pad = 3  # FAST keeps this many pixels off the edge of the image it is given
        x0, y0 = EDGE_PX - pad, EDGE_PX - pad
        interior = img[y0 : lh - y0, x0 : lw - x0]
        many_gaps_before = self._many_gaps.get(level, False)
        if many_gaps_before:
            found = list(self._fast_low.detect(interior))
            xy = _points(found, x0, y0)
            resp = _responses(found)
            cells = grid.cell_of(xy)
            strong = resp >= self.config.fast_high
            occupied = np.zeros(grid.rows * grid.cols, dtype=bool)
            occupied[cells[strong]] = True
            self._many_gaps[level] = self._has_many_gaps(occupied, grid)
            use = np.flatnonzero(strong | ~occupied[cells])
            if use.size < len(found):
                found = [found[i] for i in use.tolist()]
                xy, resp = xy[use], resp[use]
            return found, xy, resp

        strong_kps = self._fast_high.detect(interior)
        strong_xy = _points(strong_kps, x0, y0)
        occupied = np.zeros(grid.rows * grid.cols, dtype=bool)
        occupied[grid.cell_of(strong_xy)] = True
        self._many_gaps[level] = self._has_many_gaps(occupied, grid)
        parts: list[Sequence[cv2.KeyPoint]] = [strong_kps]
        xys = [strong_xy]
        for row, c0, c1 in empty_cell_runs(occupied.reshape(grid.rows, grid.cols)):
            rx0 = max(x0, int(np.floor(grid.origin_x + c0 * grid.cell_w)) - pad)
            rx1 = min(lw - x0, int(np.ceil(grid.origin_x + c1 * grid.cell_w)) + pad)
            ry0 = max(y0, int(np.floor(grid.origin_y + row * grid.cell_h)) - pad)
            ry1 = min(lh - y0, int(np.ceil(grid.origin_y + (row + 1) * grid.cell_h)) + pad)
            weak = self._fast_low.detect(img[ry0:ry1, rx0:rx1])
            if weak:
                parts.append(weak)
                xys.append(_points(weak, rx0, ry0))
        cv_kps = [k for part in parts for k in part]
        return cv_kps, np.concatenate(xys), _responses(cv_kps)

    @staticmethod
    def _has_many_gaps(occupied: NDArray[np.bool_], grid: CellGrid) -> bool:
        """True when per-run FAST calls would outnumber about half the grid rows."""
        runs = empty_cell_runs(occupied.reshape(grid.rows, grid.cols))
        return len(runs) > grid.rows // 2 + 1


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


def _concat(parts: list[Keypoints]) -> Keypoints:
    return Keypoints(
        xy=np.concatenate([p.xy for p in parts]),
        octave=np.concatenate([p.octave for p in parts]),
        angle=np.concatenate([p.angle for p in parts]),
        response=np.concatenate([p.response for p in parts]),
        descriptors=np.concatenate([p.descriptors for p in parts]),
    )
