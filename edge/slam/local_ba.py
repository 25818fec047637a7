"""Local bundle adjustment over a keyframe's covisible window, against the shared map.

``LocalBundleAdjuster(solver)(map, kf, should_stop)``: gather (under the lock) the window —
``kf`` and its best covisible keyframes — the points they see, and the other keyframes
seeing those points (held fixed); solve outside the lock; write back (under the lock) the
poses and points that still exist, and erase the observations the solver rejected.
``should_stop`` (optional) is passed to the solver, which ends early when it answers True
(a new keyframe waits); what it reached until then is written back.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Protocol

import numpy as np

from edge.slam.bundle_adjustment import BAProblem, BAResult, solve_schur
from edge.slam.keyframe import KeyFrame
from edge.slam.map import Map
from edge.types import RectifiedCamera

log = logging.getLogger(__name__)



class Solver(Protocol):
    """Solves a :class:`BAProblem`; stops early when ``should_stop()`` answers True."""

    def __call__(
        self, problem: BAProblem, cam: RectifiedCamera, *,
        should_stop: Callable[[], bool] | None = None,
    ) -> BAResult: ...


class LocalBundleAdjuster:
    """Callable used by :class:`~edge.slam.local_mapping.LocalMapping` after each keyframe."""

    def __init__(self, window: int = 10, max_fixed: int = 10, solver: Solver = solve_schur):
        self.window = window
        self.max_fixed = max_fixed
        self.solver = solver

    def __call__(
        self, slam_map: Map, kf: KeyFrame, should_stop: Callable[[], bool] | None = None
    ) -> None:
        with slam_map.lock:
            gathered = self._gather(slam_map, kf)
            map_id = slam_map.map_id
        if gathered is None:
            return
        problem, kfs, rows, uids = gathered
        result = self.solver(problem, kf.camera, should_stop=should_stop)
        with slam_map.lock:
            if slam_map.map_id != map_id:
                return  # a new map was started meanwhile: rows index the old table
            self._write_back(slam_map, problem, result, kfs=kfs, rows=rows, uids=uids)

    def _gather(
        self, m: Map, kf: KeyFrame
    ) -> tuple[BAProblem, list[KeyFrame], np.ndarray, np.ndarray] | None:
        if kf.id not in m.keyframes:
            return None
        local = [kf] + [m.keyframes[k] for k in kf.best_covisible(self.window - 1)
                        if k in m.keyframes]
        rows = m.local_point_rows(local)
        if rows.shape[0] < 10:
            return None
        local_ids = {k.id for k in local}
        fixed: dict[int, KeyFrame] = {}
        obs = m.points.observations
        pose_of: dict[int, int] = {k.id: i for i, k in enumerate(local)}
        o_pose: list[int] = []
        o_point: list[int] = []
        o_kp: list[int] = []
        for j, r in enumerate(rows.tolist()):
            for kf_id, kp in obs[r].items():
                if kf_id not in pose_of:
                    other = m.keyframes.get(kf_id)
                    if other is None or len(fixed) >= self.max_fixed:
                        continue
                    fixed[kf_id] = other
                    pose_of[kf_id] = len(local) + len(fixed) - 1
                o_pose.append(pose_of[kf_id])
                o_point.append(j)
                o_kp.append(kp)
        kfs = local + list(fixed.values())
        is_fixed = np.array([k.id not in local_ids for k in kfs])
        if not is_fixed.any():
            is_fixed[int(np.argmin([k.id for k in kfs]))] = True  # fix the gauge
        op = np.asarray(o_pose, np.int64)
        kp = np.asarray(o_kp, np.int64)
        uv = np.empty((op.shape[0], 2))
        ur = np.empty(op.shape[0])
        isig = np.empty(op.shape[0])
        for i, k in enumerate(kfs):
            sel = op == i
            uv[sel] = k.uv[kp[sel]]
            ur[sel] = k.u_right[kp[sel]]
            isig[sel] = k.inv_sigma2[kp[sel]]
        problem = BAProblem(
            poses=np.array([k.T_cam_world for k in kfs]),
            fixed=is_fixed,
            xyz=m.points.xyz[rows].copy(),
            obs_pose=op,
            obs_point=np.asarray(o_point, np.int64),
            uv=uv,
            u_right=ur,
            inv_sigma2=isig,
        )
        return problem, kfs, rows, m.points.uid[rows].copy()

    def _write_back(
        self, m: Map, problem: BAProblem, result: BAResult, *, kfs: list[KeyFrame],
        rows: np.ndarray, uids: np.ndarray,
    ) -> None:
        for i, k in enumerate(kfs):
            if not problem.fixed[i] and k.id in m.keyframes:
                k.T_cam_world = result.poses[i]
        same = m.points.alive[rows] & (m.points.uid[rows] == uids)
        m.points.xyz[rows[same]] = result.xyz[same]
        bad = np.flatnonzero(~result.inlier)
        n_erased = 0
        for o in bad.tolist():
            j = int(problem.obs_point[o])
            if not same[j]:
                continue
            k = kfs[int(problem.obs_pose[o])]
            if k.id in m.keyframes and m.points.alive[rows[j]]:
                m.erase_observation(int(rows[j]), k)
                n_erased += 1
        log.debug("local BA: %d keyframes (%d fixed), %d points, %d observations, %d rejected%s",
                  len(kfs), int(problem.fixed.sum()), rows.shape[0], problem.obs_pose.shape[0],
                  n_erased, " (interrupted)" if result.interrupted else "")
