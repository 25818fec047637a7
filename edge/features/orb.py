"""Grid-bucketed pyramid ORB extractor (in the spirit of ORB-SLAM2's ``ORBextractor``).

Per image:

1. an 8-level pyramid, scale 1.2 (:mod:`edge.features.pyramid`);
2. per level, ONE ``cv2.FAST`` call (non-max suppressed) at the low threshold (7) over the
   level's interior (at least ``EDGE_PX`` = 19 px from the border, so the descriptor patch fits).
   FAST's score does not depend on the threshold, and a corner scoring >= 20 is only ever
   suppressed by a stronger one, so the corners scoring >= 20 are exactly what FAST at the high
   threshold (20) finds. ORB-SLAM2's rule, "high threshold per ~30 px cell, the low one in cells
   where nothing was found", is then one vectorised filter over all levels: a weak corner is kept
   only in a cell without a strong one;
3. per level, a quota of keypoints (a geometric series over levels, as ORB-SLAM2 does) spread over
   the cells, round-robin, strongest first (:func:`edge.features.grid.spread_over_grid_groups`,
   all levels in one pass); what a level cannot fill passes on to the next one, so a fine texture
   that has no corners at full resolution still yields the target count;
4. orientation by intensity centroid over a disc of radius 15 on the level image (vectorised);
5. rBRIEF descriptors by OpenCV's ORB (``cv2.ORB.compute``) on the level image, which OpenCV blurs
   with a 7x7 Gaussian (sigma 2), as ORB-SLAM2 does.

Cost per 752x480 image (one core, ~1200 keypoints): the FAST scans, OpenCV's blur + descriptors
and the pyramid are most of it; the Python around them is a fixed handful of calls per level.
``python -m bench.frontend_speed`` measures it.

Coordinates are returned in level 0 with the exact pyramid mapping (see ``pyramid.py``).
OpenCV releases the GIL in FAST, resize and compute, so two extractors (left and right images) can
run in two threads; see :mod:`edge.features.frontend`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.features.grid import CellGrid, spread_over_grid_groups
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

    Not safe to share between threads (it owns OpenCV detector objects); use one per thread and
    per image stream.
    """

    def __init__(self, config: OrbConfig | None = None) -> None:
        self.config = config or OrbConfig()
        c = self.config
        if c.fast_low > c.fast_high:
            raise ValueError("OrbConfig: fast_low must not exceed fast_high")
        self._fast_low = cv2.FastFeatureDetector.create(c.fast_low, True)
        self._orb = cv2.ORB.create(
            nfeatures=1, scaleFactor=c.scale_factor, nlevels=1, edgeThreshold=EDGE_PX,
            firstLevel=0, WTA_K=2, patchSize=2 * HALF_PATCH + 1,
        )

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
        pyramid = build_pyramid(image, c.n_levels, c.scale_factor)
        n_total = c.n_features if c.n_features is not None else features_for_size(w, h)
        quotas = level_quotas(n_total, c.n_levels, c.scale_factor)
        cand = self._candidates(pyramid)
        if callable(exclude):
            exclude = exclude()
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
            return Keypoints.empty(), pyramid
        src = chosen if keep is None else keep[chosen]
        xy, resp, level = xy[chosen], resp[chosen], level[chosen]
        return self._describe(pyramid, [cv_kps[i] for i in src.tolist()], xy, resp, level), pyramid

    def _candidates(
        self, pyramid: ImagePyramid
    ) -> tuple[list[cv2.KeyPoint], NDArray[np.float32], NDArray[np.float32],
               NDArray[np.int64], NDArray[np.int64]] | None:
        """FAST corners of all levels: strong ones everywhere, weak ones in cells without one.

        Returns ``None`` when there is none, else the OpenCV keypoints (positions relative to the
        level's interior: do not use them), their level positions ``(n, 2)`` float32, FAST
        scores ``(n,)`` float32, level ``(n,)`` int64 and cell ``(n,)`` int64 (numbered across
        levels, level by level).
        """
        c = self.config
        pad = 3  # FAST keeps this many pixels off the edge of the image it is given
        kps: list[cv2.KeyPoint] = []
        xys: list[NDArray[np.float32]] = []
        levels: list[NDArray[np.int64]] = []
        cells: list[NDArray[np.int64]] = []
        n_cells = 0
        for lvl, img in enumerate(pyramid.levels):
            lh, lw = img.shape
            if lh <= 2 * EDGE_PX + 1 or lw <= 2 * EDGE_PX + 1:
                continue
            o = EDGE_PX - pad
            found = self._fast_low.detect(img[o : lh - o, o : lw - o])
            grid = CellGrid.covering(EDGE_PX, EDGE_PX, lw - 2 * EDGE_PX, lh - 2 * EDGE_PX,
                                     c.cell_px)
            if found:
                xy = _points(found, o, o)
                kps.extend(found)
                xys.append(xy)
                levels.append(np.full(len(found), lvl, dtype=np.int64))
                cells.append(grid.cell_of(xy) + n_cells)
            n_cells += grid.rows * grid.cols
        if not kps:
            return None
        xy_all = np.concatenate(xys)
        resp = _responses(kps)
        cell = np.concatenate(cells)
        strong = resp >= c.fast_high
        occupied = np.zeros(n_cells, dtype=bool)
        occupied[cell[strong]] = True
        use = np.flatnonzero(strong | ~occupied[cell])
        level = np.concatenate(levels)
        if use.size < len(kps):
            kps = [kps[i] for i in use.tolist()]
            xy_all, resp, level, cell = xy_all[use], resp[use], level[use], cell[use]
        return kps, xy_all, resp, level, cell

    def _describe(
        self,
        pyramid: ImagePyramid,
        selected: list[cv2.KeyPoint],
        xy: NDArray[np.float32],
        resp: NDArray[np.float32],
        level: NDArray[np.int64],
    ) -> Keypoints:
        """Orientation and descriptors of the chosen candidates (grouped by level, ascending)."""
        xi = np.rint(xy[:, 0]).astype(np.intp)
        yi = np.rint(xy[:, 1]).astype(np.intp)
        bounds = np.searchsorted(level, np.arange(self.config.n_levels + 1))
        angle = np.empty(len(selected), dtype=np.float32)
        for lvl in np.unique(level).tolist():
            a, b = int(bounds[lvl]), int(bounds[lvl + 1])
            angle[a:b] = intensity_centroid_angle(pyramid.levels[lvl], xi[a:b], yi[a:b])
        # Reuse FAST's keypoint objects (octave 0 already): cheaper than building new ones.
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

