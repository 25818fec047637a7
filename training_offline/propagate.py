"""Step 4, propagate: carry the refined masks to every past and future frame.

The paper uses SiamMask; here (no pretrained weights) each mask is carried one frame at a time
by dense DIS flow computed around it, then re-fitted to the image with a short GrabCut in a band
around the warped mask, so errors do not accumulate as drift. A carried mask stops — the frame
gets no label rather than a wrong one — where confidence drops: its area jumps by more than
``max_area_change`` in one step, or it shrinks below the minimum. Every frame takes the mask
carried from the nearest anchor (refined frame) in time; the still object before it moves is
masked too, so the network learns the object, not its motion. :func:`propagate_vote` (what the
trainer uses) carries up to five anchors spread over time each on its own and gives every frame
the pixel-wise majority, so that one long carry's drift is outvoted.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from training_offline import parallel
from training_offline.motion import flow
from training_offline.refine import grabcut, grow, keep_touching

U8 = NDArray[np.uint8]
BoolMap = NDArray[np.bool_]


@dataclass(frozen=True)
class PropagateParams:
    max_area_change: float = 0.35
    min_px_1280: int = 150
    grabcut_iters: int = 2
    band_px_1280: int = 9
    min_fit_agreement: float = 0.85
    max_fit_growth: float = 1.03


def select_anchors(masks: dict[int, BoolMap], area_band: float = 1.33, min_votes: int = 3,
                   evidence: dict[int, int] | None = None, min_evidence: int = 0
                   ) -> dict[int, BoolMap]:
    """Keep the group of refined masks that agree with each other and carry most evidence;
    drop the rest.

    Two masks agree when their areas are within ``area_band`` times (an object's size changes
    little over a second; a partial mask at the motion onset, or one leaking into the
    background, does not) and their centroids are within 1.5 object sizes. Each mask proposes
    the group of masks that agree with it; fewer than ``min_votes`` agreeing masks are no
    object at all (a moving object is seen moving on several frames; a flow artefact at an
    occlusion edge is not). Of the groups left, the one whose masks hold most ``evidence``
    (per frame: the SLAM's motion-verified outliers on the mask — what the windows found) wins,
    and it must hold at least ``min_evidence``; without evidence, the largest group wins (a
    consensus, so that half of the masks may be wrong without pulling the choice their way).
    """
    if len(masks) < min_votes:
        return {}
    keys = sorted(masks)
    area = np.array([float(masks[i].sum()) for i in keys])
    cen = np.stack([np.argwhere(masks[i]).mean(axis=0) for i in keys])
    size = np.sqrt(np.maximum(area, 1.0))
    ratio = area[:, None] / np.maximum(area[None, :], 1.0)
    dist = np.linalg.norm(cen[:, None] - cen[None, :], axis=2)
    agree = (ratio <= area_band) & (ratio >= 1 / area_band) & (
        dist <= 1.5 * np.minimum(size[:, None], size[None, :]))
    votes = agree.sum(axis=1)
    if evidence is None:
        score = votes.astype(np.float64)
    else:
        ev = np.array([float(evidence.get(i, 0)) for i in keys])
        # ties (no evidence anywhere) fall back to the consensus size
        score = agree.astype(np.float64) @ ev + votes * 1e-3
        score[agree.astype(np.float64) @ ev < min_evidence] = -1.0
    score[votes < min_votes] = -1.0
    best = int(np.argmax(score))
    if score[best] < 0:
        return {}  # too few masks agree (or they hold too little evidence): noise
    return {keys[j]: masks[keys[j]] for j in np.flatnonzero(agree[best])}


def bbox(mask: BoolMap) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(mask)
    return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1


def carry(mask: BoolMap, img_from: U8, img_to: U8, p: PropagateParams) -> BoolMap | None:
    """``mask`` of ``img_from`` carried to ``img_to`` (None when confidence drops)."""
    h, w = mask.shape
    scale = w / 1280.0
    roi = grow(bbox(mask), 0.5, w, h)
    pad = max(16, round(48 * scale))
    x0, y0 = max(0, roi[0] - pad), max(0, roi[1] - pad)
    x1, y1 = min(w, roi[2] + pad), min(h, roi[3] + pad)
    a = np.ascontiguousarray(img_to[y0:y1, x0:x1])
    b = np.ascontiguousarray(img_from[y0:y1, x0:x1])
    f = flow(a, b)  # for each pixel of the new frame: where it was
    ys, xs = np.mgrid[0:y1 - y0, 0:x1 - x0].astype(np.float32)
    src = mask[y0:y1, x0:x1].astype(np.float32)
    warped_crop = cv2.remap(src, xs + f[..., 0], ys + f[..., 1], cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0.5
    warped = np.zeros((h, w), bool)
    warped[y0:y1, x0:x1] = warped_crop
    min_px = p.min_px_1280 * scale * scale
    if warped.sum() < min_px:
        return None
    band = max(3, round(p.band_px_1280 * scale))
    ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * band + 1, 2 * band + 1))
    outer = cv2.dilate(warped.astype(np.uint8), ker) > 0
    fitted = keep_touching(grabcut_band(img_to, warped, outer, p.grabcut_iters), warped)
    # GrabCut corrects the flow's small drift at the object's edges; where it disagrees more
    # (object and background alike in grey levels), the flow alone is the better guess
    inter = float((fitted & warped).sum())
    union = float((fitted | warped).sum())
    if union == 0 or inter / union < p.min_fit_agreement or (
            fitted.sum() > p.max_fit_growth * warped.sum()):
        fitted = warped
    area0, area1 = float(mask.sum()), float(fitted.sum())
    if area1 < min_px or abs(area1 - area0) > p.max_area_change * area0:
        return None
    return fitted


def grabcut_band(image: U8, warped: BoolMap, outer: BoolMap, iters: int) -> BoolMap:
    """GrabCut seeded by the warped mask (its eroded centre sure foreground), kept inside
    ``outer``."""
    if not warped.any():
        return warped
    roi = grow(bbox(outer), 0.1, image.shape[1], image.shape[0])
    return grabcut(image, warped, roi, iters) & outer


def propagate(anchors: dict[int, BoolMap], images: Callable[[int], U8], n: int,
              p: PropagateParams, on_step: Callable[[], None] | None = None,
              reach: tuple[int, int] | None = None) -> dict[int, BoolMap]:
    """A mask for every frame position ``0..n-1`` that the anchors reach (see the module);
    ``reach = (lo, hi)`` carries them over frames ``lo..hi-1`` only."""
    lo, hi = reach if reach is not None else (0, n)
    best: dict[int, tuple[int, BoolMap]] = {i: (0, m) for i, m in anchors.items()
                                            if lo <= i < hi}
    for direction in (1, -1):
        cur: BoolMap | None = None
        dist = 0
        order = range(lo, hi) if direction == 1 else range(hi - 1, lo - 1, -1)
        prev_i = -1
        for i in order:
            if i in anchors:
                cur, dist = anchors[i], 0
            elif cur is not None:
                cur = carry(cur, images(prev_i), images(i), p)
                dist += 1
                if cur is not None and (i not in best or best[i][0] > dist):
                    best[i] = (dist, cur)
            prev_i = i
            if on_step is not None:
                on_step()
    return {i: m for i, (_, m) in sorted(best.items())}


def vote_sources(anchors: dict[int, BoolMap], sources: int, spacing: int | None = None
                 ) -> list[int]:
    """Anchor frames spread over time, each carried alone: ``sources`` of them, or one per
    ``spacing`` frames of the anchors' span when that is more (a long recording whose object
    moves for a minute has anchors all along it)."""
    keys = sorted(anchors)
    count = min(sources, len(keys))
    if spacing:
        count = min(len(keys), max(count, (keys[-1] - keys[0]) // spacing + 1))
    pick = [keys[round(float(t))] for t in np.linspace(0, len(keys) - 1, count)]
    return sorted(set(pick))


def source_reach(srcs: list[int], n: int, k: int) -> list[tuple[int, int]]:
    """Per source, the frames ``(lo, hi)`` it is carried over: those for which it is one of the
    ``k`` sources nearest in time (every frame when there are at most ``k``). Each frame is then
    voted on by its ``k`` nearest sources, a carry is as short as the anchors allow, and the
    total work stays ``k`` carries per frame."""
    s = np.asarray(srcs, np.int64)
    if s.size <= k:
        return [(0, n)] * int(s.size)
    near = np.argsort(np.abs(np.arange(n)[:, None] - s[None, :]), axis=1, kind="stable")[:, :k]
    out = []
    for j in range(s.size):
        rows = np.flatnonzero((near == j).any(axis=1))
        out.append((int(rows.min()), int(rows.max()) + 1))
    return out


class _Votes:
    """Pixel-wise vote counts per frame, filled one carried source at a time (a source's masks
    can be dropped once counted: a long recording holds ``n`` count maps, not ``k n`` masks)."""

    def __init__(self) -> None:
        self.votes: dict[int, NDArray[np.uint8]] = {}
        self.count: dict[int, int] = {}

    def add(self, one: dict[int, BoolMap]) -> None:
        for i, m in one.items():
            v = self.votes.get(i)
            if v is None:
                v = self.votes[i] = np.zeros(m.shape, np.uint8)
                self.count[i] = 0
            v += m
            self.count[i] += 1

    def result(self, anchors: dict[int, BoolMap]) -> dict[int, BoolMap]:
        """Each frame's pixel-wise majority of the masks that reached it; anchor frames keep
        their refined mask."""
        # a strict majority: 2 v > count, i.e. v > count // 2 for integers
        out = {i: v > self.count[i] // 2 for i, v in self.votes.items()}
        out.update(anchors)
        return {i: m for i, m in sorted(out.items()) if m.any()}


def propagate_vote(anchors: dict[int, BoolMap], images: Callable[[int], U8], n: int,
                   p: PropagateParams, sources: int = 5,
                   on_step: Callable[[], None] | None = None,
                   spacing: int | None = None) -> dict[int, BoolMap]:
    """Carry each source anchor (:func:`vote_sources`) alone over the frames it is one of the
    ``sources`` nearest sources of (:func:`source_reach`), then give each frame the pixel-wise
    majority of the masks that reached it: the drift of one long carry is outvoted by the
    others. Anchor frames keep their refined mask."""
    if not anchors:
        return {}
    srcs = vote_sources(anchors, sources, spacing)
    votes = _Votes()
    for a, r in zip(srcs, source_reach(srcs, n, sources), strict=True):
        votes.add(propagate({a: anchors[a]}, images, n, p, on_step, r))
    return votes.result(anchors)


def _propagate_task(item: tuple[int, BoolMap, tuple[int, int]]) -> dict[int, BoolMap]:
    w = parallel.WORKER
    a, mask, reach = item
    return propagate({a: mask}, w["images"].__getitem__, w["n"], w["params"], reach=reach)


def propagate_vote_in(recording: Path, anchors: dict[int, BoolMap], n: int, p: PropagateParams,
                      sources: int = 5, jobs: int = 1,
                      on_source: Callable[[int], None] | None = None,
                      spacing: int | None = None) -> dict[int, BoolMap]:
    """:func:`propagate_vote` on a recording's images, the sources carried ``jobs`` at a time
    in worker threads; ``on_source(k)`` after the k-th source."""
    if not anchors:
        return {}
    srcs = vote_sources(anchors, sources, spacing)
    items = [(a, anchors[a], r) for a, r in zip(srcs, source_reach(srcs, n, sources),
                                                 strict=True)]
    votes = _Votes()
    shared = {"n": n, "params": p}
    for k, one in enumerate(parallel.run_all(_propagate_task, items, recording, shared, jobs)):
        votes.add(one)
        if on_source is not None:
            on_source(k + 1)
    return votes.result(anchors)
