"""The map: keyframes, map points and the covisibility between keyframes, behind one lock.

Tracking and the local-mapping worker share a :class:`Map`; each holds ``map.lock`` while it
reads or changes it (bundle adjustment computes outside the lock and writes back inside).
"""

from __future__ import annotations

import logging
import threading
from collections import Counter

import numpy as np
from numpy.typing import NDArray

from edge.features.types import LEVEL_SCALE
from edge.slam.geometry import backproject_stereo
from edge.slam.keyframe import KeyFrame
from edge.slam.map_point import MapPoints, Rows

log = logging.getLogger(__name__)

F64 = NDArray[np.float64]

#: Two keyframes are covisible when they share at least this many points.
COVISIBILITY_MIN_SHARED = 15


class Map:
    """Keyframes by id and a :class:`MapPoints` table; ``map_id`` counts restarts."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.keyframes: dict[int, KeyFrame] = {}
        self.points = MapPoints()
        self.map_id = 0
        self._next_kf_id = 0

    def new_keyframe_id(self) -> int:
        kf_id = self._next_kf_id
        self._next_kf_id += 1
        return kf_id

    def reset(self) -> None:
        """Forget everything and start map ``map_id + 1``.

        Keyframe ids and point uids keep increasing: both stay unique for the whole run. Point
        *rows* start again at 0, so whoever keeps rows across calls (local mapping) must check
        ``map_id`` first.
        """
        with self.lock:
            self.keyframes.clear()
            self.points = MapPoints(first_uid=self.points.next_uid)
            self.map_id += 1

    # -- points ----------------------------------------------------------------------------
    def add_observation(self, row: int, kf: KeyFrame, kp: int) -> None:
        """Record that keypoint ``kp`` of ``kf`` sees point ``row``."""
        obs = self.points.observations[row]
        if kf.id in obs:
            return
        obs[kf.id] = kp
        kf.point_rows[kp] = row
        self.points.n_obs[row] += 2 if np.isfinite(kf.u_right[kp]) else 1

    def create_points(self, kf: KeyFrame, kps: NDArray[np.intp], xyz: F64) -> Rows:
        """New points at ``xyz (m, 3)`` observed by keypoints ``kps (m,)`` of ``kf``."""
        kps = np.asarray(kps, dtype=np.intp)
        center = kf.center
        d = xyz - center
        dist = np.linalg.norm(d, axis=1)
        normal = d / np.maximum(dist, 1e-12)[:, None]
        rows = self.points.add(
            xyz, kf.keypoints.descriptors[kps], normal=normal, ref_dist=dist,
            ref_octave=kf.keypoints.octave[kps], first_kf=kf.id,
        )
        obs = self.points.observations
        for r, k in zip(rows.tolist(), kps.tolist(), strict=True):
            obs[r][kf.id] = k
        kf.point_rows[kps] = rows
        self.points.n_obs[rows] = np.where(np.isfinite(kf.u_right[kps]), 2, 1)
        return rows

    def create_stereo_points(self, kf: KeyFrame, kps: NDArray[np.intp]) -> Rows:
        """New points from the stereo depth of keypoints ``kps`` of ``kf``."""
        cam = kf.camera
        xyz = backproject_stereo(
            kf.uv[kps], kf.depth_m[kps], kf.T_world_cam, fx=cam.fx, fy=cam.fy, cx=cam.cx,
            cy=cam.cy,
        )
        return self.create_points(kf, kps, xyz)

    def erase_point(self, row: int) -> None:
        """Remove a point and every keyframe's reference to it."""
        for kf_id, kp in self.points.observations[row].items():
            kf = self.keyframes.get(kf_id)
            if kf is not None and kf.point_rows[kp] == row:
                kf.point_rows[kp] = -1
        self.points.release(row)

    def erase_observation(self, row: int, kf: KeyFrame) -> None:
        """Drop ``kf``'s observation of ``row``; erase the point if nobody sees it any more."""
        kp = self.points.observations[row].pop(kf.id, None)
        if kp is not None:
            self.points.n_obs[row] -= 2 if np.isfinite(kf.u_right[kp]) else 1
            if kf.point_rows[kp] == row:
                kf.point_rows[kp] = -1
        if not self.points.observations[row]:
            self.points.release(row)

    def update_point_stats(self, rows: Rows) -> None:
        """Refresh normal, reference distance/level and representative descriptor of points.

        The normal is the mean viewing direction over the observing keyframes; the reference
        is the creating keyframe's observation (the first remaining one if that keyframe is
        gone). The representative descriptor is the observed one with the least median
        Hamming distance to the others (ORB-SLAM2's choice), for points seen 3 times or more.
        Vectorised over all observations; only the dict walk is a Python loop.
        """
        pts = self.points
        rows = np.asarray(rows, dtype=np.int64)
        rows = rows[pts.alive[rows]]
        kf_index = {k: i for i, k in enumerate(self.keyframes)}
        kf_list = list(self.keyframes.values())
        o_row: list[int] = []
        o_kf: list[int] = []
        o_kp: list[int] = []
        for j, r in enumerate(rows.tolist()):
            for k, i in pts.observations[r].items():
                ki = kf_index.get(k)
                if ki is not None:
                    o_row.append(j)
                    o_kf.append(ki)
                    o_kp.append(i)
        if not o_row:
            return
        orow = np.asarray(o_row, np.int64)
        okf = np.asarray(o_kf, np.int64)
        centers = np.array([k.center for k in kf_list])
        ids = np.array([k.id for k in kf_list], np.int64)
        d = pts.xyz[rows[orow]] - centers[okf]
        dist = np.linalg.norm(d, axis=1)
        unit = d / np.maximum(dist, 1e-12)[:, None]
        m = rows.shape[0]
        mean = np.zeros((m, 3))
        np.add.at(mean, orow, unit)
        seen = np.bincount(orow, minlength=m) > 0
        norm = np.linalg.norm(mean, axis=1, keepdims=True)
        pts.normal[rows[seen]] = (mean / np.maximum(norm, 1e-12))[seen]
        octave = np.array([kf_list[a].keypoints.octave[b] for a, b in zip(o_kf, o_kp,
                                                                           strict=True)])
        # reference observation: the creating keyframe's, else the first listed
        is_first = ids[okf] == pts.first_kf[rows[orow]]
        order = np.lexsort((~is_first, orow))
        head = np.ones(order.shape[0], bool)
        head[1:] = orow[order][1:] != orow[order][:-1]
        ref = order[head]
        pts.ref_dist[rows[orow[ref]]] = dist[ref]
        pts.ref_octave[rows[orow[ref]]] = octave[ref]
        counts = np.bincount(orow, minlength=m)
        by_row = np.argsort(orow, kind="stable")
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        for j in np.flatnonzero(counts > 2).tolist():
            sel = by_row[starts[j] : starts[j] + counts[j]]
            desc = np.array([kf_list[o_kf[t]].keypoints.descriptors[o_kp[t]] for t in sel])
            x = np.bitwise_count(desc[:, None, :] ^ desc[None, :, :]).sum(axis=2)
            pts.descriptor[rows[j]] = desc[int(np.argmin(np.median(x, axis=1)))]

    def max_distance(self, rows: Rows) -> F64:
        """Farthest distance at which each point can still be detected (scale invariance)."""
        pts = self.points
        return pts.ref_dist[rows] * LEVEL_SCALE[pts.ref_octave[rows]] * 1.2

    # -- keyframes ---------------------------------------------------------------------------
    def add_keyframe(self, kf: KeyFrame) -> None:
        self.keyframes[kf.id] = kf

    def update_covisibility(self, kf: KeyFrame) -> None:
        """Recount the points ``kf`` shares with other keyframes, on both sides."""
        counts: Counter[int] = Counter()
        obs = self.points.observations
        for r in kf.point_rows[kf.point_rows >= 0].tolist():
            counts.update(obs[r].keys())
        counts.pop(kf.id, None)
        strong = {k: c for k, c in counts.items() if c >= COVISIBILITY_MIN_SHARED and
                  k in self.keyframes}
        if not strong and counts:
            k, c = max(((k, c) for k, c in counts.items() if k in self.keyframes),
                       key=lambda kv: kv[1], default=(-1, 0))
            if k >= 0:
                strong = {k: c}
        for other in list(kf.covisible):
            if other not in strong and other in self.keyframes:
                self.keyframes[other].covisible.pop(kf.id, None)
        kf.covisible = strong
        for k, c in strong.items():
            self.keyframes[k].covisible[kf.id] = c

    def local_keyframes(self, kf: KeyFrame, n: int) -> list[KeyFrame]:
        """``kf``, its ``n`` best covisible keyframes, and the best neighbours of those."""
        seen = {kf.id}
        out = [kf]
        first = [self.keyframes[k] for k in kf.best_covisible(n) if k in self.keyframes]
        for k in first:
            if k.id not in seen:
                seen.add(k.id)
                out.append(k)
        for k in first:
            for k2 in k.best_covisible(3):
                if k2 not in seen and k2 in self.keyframes and len(out) < 2 * n + 1:
                    seen.add(k2)
                    out.append(self.keyframes[k2])
        return out

    def local_point_rows(self, kfs: list[KeyFrame], exclude: Rows | None = None) -> Rows:
        """Live point rows seen by any of ``kfs`` and not in ``exclude``, ascending, unique.

        Marked in one boolean array over the table (linear time, no sort of the keyframes'
        concatenated rows)."""
        if not kfs:
            return np.zeros(0, np.int64)
        seen = np.zeros(self.points.alive.shape[0], np.bool_)
        for k in kfs:
            seen[k.point_rows[k.point_rows >= 0]] = True
        seen &= self.points.alive
        if exclude is not None:
            seen[exclude] = False
        return np.flatnonzero(seen).astype(np.int64, copy=False)

    def erase_keyframe(self, kf_id: int) -> None:
        """Remove a keyframe, its observations, and points left without any observation."""
        kf = self.keyframes.pop(kf_id, None)
        if kf is None:
            return
        kps = np.flatnonzero(kf.point_rows >= 0)
        for k, r in zip(kps.tolist(), kf.point_rows[kps].tolist(), strict=True):
            obs = self.points.observations[r]
            if obs.pop(kf_id, None) is not None:
                self.points.n_obs[r] -= 2 if np.isfinite(kf.u_right[k]) else 1
            if not obs and self.points.alive[r]:
                self.points.release(r)
        for other in kf.covisible:
            if other in self.keyframes:
                self.keyframes[other].covisible.pop(kf_id, None)
        kf.bad = True
