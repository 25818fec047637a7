"""Step 3, refine: dynamic windows → boxes → the moving object's mask on the central frames.

1. The windows that fired on a frame are merged into boxes (overlapping rectangles → the bounding
   box of each overlap group).
2. Boxes of nearby frames that overlap form one *event* (one object starting to move); its central
   frame is the one with the most windows.
3. On the central frame and the frames around it (``±k``, ``k`` = 15 at 30 Hz, scaled with the
   rate), inside the box grown by a margin, the object is segmented class-agnostically (the paper
   uses COSNet; no pretrained weights are reachable here): dense DIS flow to frames ``gap`` and
   ``2·gap`` later and earlier (``gap`` = 4 frames at 30 Hz, scaled with the rate), its
   residual against the static-world model
   (:mod:`training_offline.motion`), reliable pixels only; pixels moving in the majority of the
   pairs are the motion core; GrabCut, seeded by the core (probable foreground) and the box's
   border (background), snaps it to the object's edges.
4. The motion check: a frame of an event whose core is too small, or that covers most of the box
   (the whole crop moves: a wrong camera model, not an object), gives no mask; an event with no
   masked frame is dropped. Each mask keeps its evidence: the motion-verified SLAM outliers on
   it, by which :func:`training_offline.propagate.select_anchors` chooses among the events.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from training_offline import parallel
from training_offline.harvest import Harvest
from training_offline.motion import dense_candidates, dense_flow

U8 = NDArray[np.uint8]
BoolMap = NDArray[np.bool_]


@dataclass(frozen=True)
class RefineParams:
    """Parameters of the refine step (pixel sizes at 1280 px wide, scaled with the width)."""

    k_at_30hz: int = 15
    gap_at_30hz: int = 4  # frames between the flow pairs (3 at 20 Hz): scaled with the rate
    margin: float = 0.3
    motion_px_1280: float = 1.5
    min_core_px_1280: int = 400
    max_core_fraction: float = 0.6
    grabcut_iters: int = 4
    max_frames_per_event: int = 9
    texture_quantile: float = 0.5
    tighten: float = 0.7
    min_evidence: int = 3  # motion-verified SLAM outliers on the chosen masks, all together


@dataclass
class Event:
    """One object starting to move: its boxes per frame position, and the refined masks."""

    boxes: dict[int, tuple[int, int, int, int]]
    support: dict[int, int]
    masks: dict[int, BoolMap] = field(default_factory=dict)
    #: per refined frame: the SLAM's motion-verified outliers inside its mask
    evidence: dict[int, int] = field(default_factory=dict)

    @property
    def central(self) -> int:
        return max(self.support, key=lambda i: (self.support[i], -i))

    def box_near(self, i: int) -> tuple[int, int, int, int]:
        j = min(self.boxes, key=lambda f: abs(f - i))
        return self.boxes[j]


def merge_boxes(windows: NDArray[np.int64]) -> list[tuple[int, int, int, int, int]]:
    """``(k, 4)`` rectangles of one frame → ``[(x0, y0, x1, y1, count)]``, overlaps merged."""
    n = windows.shape[0]
    parent = list(range(n))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    x0, y0, x1, y1 = windows.T
    for a in range(n):
        ov = (x0[a] < x1) & (x0 < x1[a]) & (y0[a] < y1) & (y0 < y1[a])
        for b in np.flatnonzero(ov):
            ra, rb = find(a), find(int(b))
            if ra != rb:
                parent[ra] = rb
    groups: dict[int, list[int]] = {}
    for a in range(n):
        groups.setdefault(find(a), []).append(a)
    out = []
    for members in groups.values():
        m = np.asarray(members)
        out.append((int(x0[m].min()), int(y0[m].min()), int(x1[m].max()), int(y1[m].max()),
                    len(members)))
    return out


def group_events(dynamic: NDArray[np.int64], max_gap: int) -> list[Event]:
    """Merge the per-frame boxes of ``dynamic`` windows (``(k, 5)``: frame, x0, y0, x1, y1) into
    events: boxes on frames at most ``max_gap`` apart that overlap belong together."""
    events: list[Event] = []
    for i in sorted(set(dynamic[:, 0].tolist())):
        for x0, y0, x1, y1, cnt in merge_boxes(dynamic[dynamic[:, 0] == i, 1:]):
            home = None
            for ev in events:
                last = max(ev.boxes)
                if i - last > max_gap:
                    continue
                a0, b0, a1, b1 = ev.boxes[last]
                if x0 < a1 and a0 < x1 and y0 < b1 and b0 < y1:
                    home = ev
                    break
            if home is None:
                events.append(Event({i: (x0, y0, x1, y1)}, {i: cnt}))
            elif i in home.boxes:
                a0, b0, a1, b1 = home.boxes[i]
                home.boxes[i] = (min(a0, x0), min(b0, y0), max(a1, x1), max(b1, y1))
                home.support[i] += cnt
            else:
                home.boxes[i] = (x0, y0, x1, y1)
                home.support[i] = cnt
    return events


def grow(box: tuple[int, int, int, int], margin: float, width: int, height: int
         ) -> tuple[int, int, int, int]:
    x0, y0, x1, y1 = box
    mx, my = int((x1 - x0) * margin), int((y1 - y0) * margin)
    return max(0, x0 - mx), max(0, y0 - my), min(width, x1 + mx), min(height, y1 + my)


def frames_at(rate_hz: float, n_at_30hz: int) -> int:
    """A frame count given at 30 Hz, at ``rate_hz`` (at least 1): the same time span."""
    return max(1, round(n_at_30hz * rate_hz / 30.0))


def evidence(mask: BoolMap, seeds: NDArray[np.floating], r: int) -> int:
    """How many of ``seeds`` (``(m, 2)`` pixels: the SLAM's outliers whose motion a static
    world cannot explain) lie on ``mask`` or within ``r`` px of it (keypoints sit on corners,
    often right at the outline)."""
    if seeds.shape[0] == 0 or not mask.any():
        return 0
    ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    near = cv2.dilate(mask.astype(np.uint8), ker) > 0
    h, w = mask.shape
    x = np.clip(np.rint(seeds[:, 0]).astype(int), 0, w - 1)
    y = np.clip(np.rint(seeds[:, 1]).astype(int), 0, h - 1)
    return int(near[y, x].sum())


def motion_core(h: Harvest, images: Callable[[int], U8], i: int,
                roi: tuple[int, int, int, int], p: RefineParams,
                seeds: NDArray[np.floating] | None = None,
                rate_hz: float = 30.0) -> BoolMap | None:
    """The moving blob in the ROI of frame position ``i`` (full-image bool map): pixels that
    move in most measured pairs, cleaned, and of its connected parts the one holding most
    ``seeds`` (``(m, 2)`` pixels of moving SLAM points; the largest part without seeds).
    Motion is measured against each static-world model of
    :func:`~training_offline.motion.dense_candidates` (the SLAM's poses, the model fitted to
    the image); the blob holding more seeds wins, the poses' on a tie. None when no pair could
    be measured."""
    n = len(h)
    tracked = h.tracked()
    thr = p.motion_px_1280 * max(h.width / 1280.0, 0.5)
    pad = max(16, round(32 * h.width / 1280))
    x0, y0, x1, y1 = roi
    cx0, cy0 = max(0, x0 - pad), max(0, y0 - pad)
    cx1, cy1 = min(h.width, x1 + pad), min(h.height, y1 + pad)
    shape = (cy1 - cy0, cx1 - cx0)
    votes = [np.zeros(shape, np.int32), np.zeros(shape, np.int32)]
    rsum = [np.zeros(shape, np.float64), np.zeros(shape, np.float64)]
    seen = np.zeros(shape, np.int32)
    pairs = fitted_pairs = 0
    gap = frames_at(rate_hz, p.gap_at_30hz)
    for d in (gap, 2 * gap, -gap, -2 * gap):
        j = i + d
        if not 0 <= j < n or not tracked[j] or not tracked[i] or h.map_id[j] != h.map_id[i]:
            continue
        a, b = images(i), images(j)
        xy, inl = h.points(i)
        models = dense_candidates(h.K, h.T_world_cam[i], h.T_world_cam[j], a, b, xy[inl])
        xa, xb, ok = dense_flow(np.ascontiguousarray(a[cy0:cy1, cx0:cx1]),
                                np.ascontiguousarray(b[cy0:cy1, cx0:cx1]),
                                texture_quantile=p.texture_quantile, offset=(cx0, cy0))
        seen += ok.astype(np.int32)
        fitted_pairs += len(models) > 1
        res = [g.residual(xa, xb).reshape(shape) for g in models]
        for k in range(2):  # a pair without a fitted model counts the poses' residual twice
            r = res[min(k, len(res) - 1)]
            votes[k] += (ok & (r > thr)).astype(np.int32)
            rsum[k] += np.where(ok, r, 0.0)
        pairs += 1
    if pairs == 0:
        return None
    best, best_seeds = None, -1
    for k in range(2 if fitted_pairs else 1):  # no fit anywhere: the poses' votes only
        blob, on = _moving_blob(votes[k], seen, rsum[k], (x0 - cx0, y0 - cy0, x1 - cx0,
                                                           y1 - cy0), (cx0, cy0), seeds, h.width,
                                p.tighten)
        if on > best_seeds:
            best, best_seeds = blob, on
    core = np.zeros((h.height, h.width), bool)
    if best is not None:
        core[cy0:cy1, cx0:cx1] = best
    return core


def _moving_blob(votes: NDArray[np.int32], seen: NDArray[np.int32], rsum: NDArray[np.float64],
                 roi: tuple[int, int, int, int], offset: tuple[int, int],
                 seeds: NDArray[np.floating] | None, width: int, tighten: float
                 ) -> tuple[BoolMap | None, int]:
    """Of the crop's pixels moving in (nearly) every pair, inside ``roi`` (crop coordinates),
    cleaned, the connected part with most ``seeds`` (full-image pixels; ``offset``: the crop's
    corner), tightened; and the number of seeds near it. ``(None, 0)``: nothing moves."""
    # moving in (nearly) every pair, forward and backward: a pair alone also flags the
    # background the object is about to cover or has just uncovered
    sub = (votes * 4 >= 3 * np.maximum(seen, 1)) & (votes > 0)
    x0, y0, x1, y1 = roi
    sub[:y0] = False
    sub[y1:] = False
    sub[:, :x0] = False
    sub[:, x1:] = False
    k = max(3, round(5 * width / 1280) | 1)
    ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    sub8 = cv2.morphologyEx(sub.astype(np.uint8), cv2.MORPH_CLOSE, ker)
    sub8 = cv2.morphologyEx(sub8, cv2.MORPH_OPEN, ker)
    n_lab, lab, stats, _ = cv2.connectedComponentsWithStats(sub8, connectivity=8)
    if n_lab <= 1:
        return None, 0
    score = stats[1:, cv2.CC_STAT_AREA].astype(np.float64) * 1e-6
    hits = np.zeros(n_lab - 1, np.int64)
    if seeds is not None and seeds.shape[0]:
        near = cv2.dilate(lab.astype(np.float32), ker, iterations=2).astype(np.int32)
        sx = np.clip(np.rint(seeds[:, 0]).astype(int) - offset[0], 0, lab.shape[1] - 1)
        sy = np.clip(np.rint(seeds[:, 1]).astype(int) - offset[1], 0, lab.shape[0] - 1)
        got = near[sy, sx]
        hits = np.bincount(got[got > 0], minlength=n_lab)[1:]
        score += hits
    best = int(np.argmax(score))
    blob = lab == best + 1
    # dense flow bleeds across the object's outline: its residual fades from the object's
    # value to zero over several pixels; keep the part moving at least `tighten` x as much as
    # the blob's median (pixels with no reliable measure keep the blob's verdict)
    mean_res = rsum / np.maximum(seen, 1)
    measured = blob & (seen > 0)
    if tighten > 0 and measured.sum() > 10:
        level = tighten * float(np.median(mean_res[measured]))
        tight = blob & ((mean_res >= level) | (seen == 0))
        tight8 = cv2.morphologyEx(tight.astype(np.uint8), cv2.MORPH_CLOSE, ker)
        blob = keep_touching(tight8 > 0, blob & (mean_res >= level)) & blob
    return blob, int(hits[best])


#: GrabCut's cost grows with the crop's pixels (a close object at 1280x720 took seconds per
#: call); larger crops are segmented at a lower resolution and the result scaled back
GRABCUT_MAX_PX = 12_000


def grabcut(image: U8, core: BoolMap, roi: tuple[int, int, int, int], iters: int) -> BoolMap:
    """GrabCut inside ``roi``: the core probable foreground, its eroded centre foreground, the
    ROI's border background. Returns a full-image bool mask. A crop of more than
    :data:`GRABCUT_MAX_PX` pixels is segmented scaled down to that size (sure labels stay exact
    at full size)."""
    x0, y0, x1, y1 = roi
    h, w = image.shape
    gc = np.full((h, w), cv2.GC_BGD, np.uint8)
    gc[y0:y1, x0:x1] = cv2.GC_PR_BGD
    gc[core] = cv2.GC_PR_FGD
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    sure = cv2.erode(core.astype(np.uint8), k) > 0
    gc[sure] = cv2.GC_FGD
    # crop with a small border so the model only sees the ROI's neighbourhood
    pad = 8
    cx0, cy0, cx1, cy1 = max(0, x0 - pad), max(0, y0 - pad), min(w, x1 + pad), min(h, y1 + pad)
    m = gc[cy0:cy1, cx0:cx1].copy()
    if not ((m == cv2.GC_FGD) | (m == cv2.GC_PR_FGD)).any() or not (
            (m == cv2.GC_BGD) | (m == cv2.GC_PR_BGD)).any():
        return core.copy()
    crop = image[cy0:cy1, cx0:cx1]
    ch, cw = m.shape
    f = min(1.0, float(np.sqrt(GRABCUT_MAX_PX / float(ch * cw))))
    if f < 1.0:
        sw, sh = max(8, round(cw * f)), max(8, round(ch * f))
        crop = np.asarray(cv2.resize(crop, (sw, sh), interpolation=cv2.INTER_AREA), np.uint8)
        m = np.asarray(cv2.resize(m, (sw, sh), interpolation=cv2.INTER_NEAREST), np.uint8)
    bgr = np.asarray(cv2.cvtColor(np.ascontiguousarray(crop), cv2.COLOR_GRAY2BGR), np.uint8)
    bgd = np.zeros((1, 65), np.float64)
    fgd = np.zeros((1, 65), np.float64)
    cv2.grabCut(bgr, m, None, bgd, fgd, iters, cv2.GC_INIT_WITH_MASK)  # type: ignore[call-overload]
    fg = ((m == cv2.GC_FGD) | (m == cv2.GC_PR_FGD)).astype(np.uint8)
    if f < 1.0:
        fg = np.asarray(cv2.resize(fg, (cw, ch), interpolation=cv2.INTER_LINEAR), np.uint8)
        fg[sure[cy0:cy1, cx0:cx1]] = 1
        fg[gc[cy0:cy1, cx0:cx1] == cv2.GC_BGD] = 0
    out = np.zeros((h, w), bool)
    out[cy0:cy1, cx0:cx1] = fg > 0
    return out


def keep_touching(mask: BoolMap, seeds: BoolMap) -> BoolMap:
    """The connected components of ``mask`` that touch ``seeds``."""
    n, lab = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return mask
    hit = np.unique(lab[seeds & mask])
    hit = hit[hit > 0]
    return np.isin(lab, hit)


def refine_event(h: Harvest, images: Callable[[int], U8], ev: Event, rate_hz: float,
                 p: RefineParams, moving: NDArray[np.bool_]) -> None:
    """Fill ``ev.masks`` with refined masks on the frames around the event's central frame;
    ``moving`` flags the harvested points whose motion a static world cannot explain."""

    def seeds_of(i: int) -> NDArray[np.float32]:
        xy, _ = h.points(i)
        a = int(h.offsets[i])
        return xy[moving[a:a + xy.shape[0]]]

    k = frames_at(rate_hz, p.k_at_30hz)
    c = ev.central
    scale = h.width / 1280.0
    min_core = p.min_core_px_1280 * scale * scale
    lo, hi = max(0, c - k), min(len(h) - 1, c + k)
    # the central frame first, then outwards, at most max_frames_per_event frames
    order = sorted(range(lo, hi + 1), key=lambda i: abs(i - c))
    step = max(1, (hi - lo + 1) // p.max_frames_per_event)
    chosen = [i for i in order if (i - c) % step == 0][: p.max_frames_per_event]
    for i in chosen:
        box = grow(ev.box_near(i), p.margin, h.width, h.height)
        seeds = seeds_of(i)
        core = motion_core(h, images, i, box, p, seeds, rate_hz)
        if core is None:
            continue
        area = int(core.sum())
        box_area = (box[2] - box[0]) * (box[3] - box[1])
        if area < min_core or area > p.max_core_fraction * box_area:
            continue
        ys, xs = np.nonzero(core)
        tight = grow((int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1),
                     0.25, h.width, h.height)
        mask = grabcut(images(i), core, tight, p.grabcut_iters)
        # GrabCut may trim the core to the object's edges or grow it by a few pixels, no more:
        # where the object's grey levels match the background's it would leak
        r = max(2, round(4 * scale))
        near = cv2.dilate(core.astype(np.uint8),
                          cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1,) * 2)) > 0
        grown = keep_touching(mask & near, core)
        # growing is trusted only a little (flow smoothing already makes the core too large)
        mask = grown if grown.sum() <= 1.05 * area else keep_touching(mask & core, core)
        if mask.sum() < 0.5 * area:
            mask = core
        if mask.sum() >= min_core:
            ev.masks[i] = mask
            ev.evidence[i] = evidence(mask, seeds, max(3, round(8 * scale)))


def _refine_task(ev: Event) -> Event:
    w = parallel.WORKER
    images = w["images"]
    refine_event(w["harvest"], images.__getitem__, ev, images.rate_hz, w["params"], w["moving"])
    return ev


def refine_events(h: Harvest, recording: Path, events: list[Event], p: RefineParams,
                  moving: NDArray[np.bool_], jobs: int = 1,
                  on_done: Callable[[int], None] | None = None) -> None:
    """:func:`refine_event` for every event (filled in place), ``jobs`` at a time in worker
    threads (each reads the recording's images itself); ``on_done(k)`` after the k-th."""
    shared = {"harvest": h, "params": p, "moving": moving}
    for k, _ in enumerate(parallel.run_all(_refine_task, events, recording, shared, jobs)):
        if on_done is not None:
            on_done(k + 1)
