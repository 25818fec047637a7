"""Keyframe culling: find the keyframes whose points the others already see (ORB-SLAM2's rule).

After each new keyframe, local mapping looks at its covisible keyframes. A keyframe is
*redundant* when more than :data:`REDUNDANT_RATIO` of its map points are each seen by at
least :data:`MIN_OTHER_OBSERVERS` other keyframes at the same or a finer scale (pyramid level
at most one above the keyframe's own). Only points with more than 3 observations (a stereo
observation counting 2) can be redundant; in stereo mode only the keyframe's close points
(stereo depth up to the close threshold) are counted at all, as ORB-SLAM2 does. The first
keyframe of a map is never culled. Removing redundant keyframes keeps the map's size
following the explored space rather than the time spent in it; the keyframe cap
(``MappingConfig.max_keyframes``) stays as the last resort.
"""

from __future__ import annotations

import numpy as np

from edge.slam.keyframe import KeyFrame
from edge.slam.map import Map

#: Share of a keyframe's points that must be redundant for the keyframe to be.
REDUNDANT_RATIO = 0.9
#: Other keyframes that must see a point (at the same or a finer scale) for it to be redundant.
MIN_OTHER_OBSERVERS = 3
#: A point needs more than this many observations (stereo counting 2) to be redundant.
MIN_POINT_OBSERVATIONS = 3


def redundant_keyframes(
    m: Map, kf: KeyFrame, *, mono: bool, close_depth_m: float
) -> list[int]:
    """Ids of ``kf``'s covisible keyframes that are redundant (``kf`` itself is not tested).

    Candidates are tested in covisibility order, each as if those found redundant before it
    were already gone (two keyframes that only duplicate each other do not both go).
    ``close_depth_m``: stereo keypoints farther than this (or without depth) are not counted
    (ignored when ``mono``). The caller holds ``m.lock`` and erases the returned keyframes.
    """
    if not m.keyframes:
        return []
    first = min(m.keyframes)
    cands = [m.keyframes[k] for k in kf.best_covisible(len(kf.covisible))
             if k in m.keyframes and k != first]
    if not cands:
        return []
    pts = m.points
    # every observation of every point the candidates see: (row, keyframe id, level)
    rows_all = np.unique(np.concatenate([c.point_rows[c.point_rows >= 0] for c in cands]))
    rows_all = rows_all[pts.alive[rows_all]]
    o_row: list[int] = []
    o_kf: list[int] = []
    o_kp: list[int] = []
    obs = pts.observations
    for r in rows_all.tolist():
        for k, i in obs[r].items():
            o_row.append(r)
            o_kf.append(k)
            o_kp.append(i)
    orow = np.asarray(o_row, np.int64)
    okf = np.asarray(o_kf, np.int64)
    okp = np.asarray(o_kp, np.int64)
    never = 1 << 20  # the level of an observation that must not count
    olevel = np.full(orow.shape[0], never, np.int64)
    oweight = np.zeros(orow.shape[0], np.int64)  # what it adds to n_obs
    for k in np.unique(okf).tolist():
        other = m.keyframes.get(k)
        if other is not None:
            sel = okf == k
            olevel[sel] = other.keypoints.octave[okp[sel]]
            oweight[sel] = np.where(np.isfinite(other.u_right[okp[sel]]), 2, 1)
    n_obs = pts.n_obs.copy()
    out: list[int] = []
    level_of = np.full(pts.capacity, -1, np.int64)
    for c in cands:
        kps = np.flatnonzero(c.point_rows >= 0)
        if not mono:
            d = c.depth_m[kps]
            kps = kps[np.isfinite(d) & (d > 0) & (d <= close_depth_m)]
        rows = c.point_rows[kps]
        alive = pts.alive[rows]
        kps, rows = kps[alive], rows[alive]
        if rows.shape[0] == 0:
            continue
        level_of[rows] = c.keypoints.octave[kps]
        lv = level_of[orow]
        ok = (lv >= 0) & (okf != c.id) & (olevel <= lv + 1)
        n_other = np.bincount(orow[ok], minlength=pts.capacity)[rows]
        level_of[rows] = -1
        redundant = (n_obs[rows] > MIN_POINT_OBSERVATIONS) & (n_other >= MIN_OTHER_OBSERVERS)
        if int(redundant.sum()) > REDUNDANT_RATIO * rows.shape[0]:
            out.append(c.id)
            gone = okf == c.id
            np.subtract.at(n_obs, orow[gone], oweight[gone])
            olevel[gone] = never
    return out
