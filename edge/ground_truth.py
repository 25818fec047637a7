"""The ATE of a run against the recording's own ground truth, for the runtime's summary.

A replayed recording that carries ground-truth poses (the synthetic samples, EuRoC) lets the
runtime tell the user at once how far its trajectory is from the truth. ``edge-bench ate`` and
``edge-bench run`` remain the full evaluation (timestamp association, penalties, success).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np
from numpy.typing import NDArray

from edge.alignment import MetricError, umeyama
from edge.types import StereoFrame

#: Ground-truth positions kept for frames not yet tracked (bounded: a lost stretch of a looped
#: replay must not grow memory without end).
MAX_PENDING = 100_000


class GroundTruthTally:
    """Pairs the positions of tracked frames with their frames' ground truth."""

    def __init__(self) -> None:
        self._pending: dict[int, NDArray[np.float64]] = {}
        self._est: list[NDArray[np.float64]] = []
        self._gt: list[NDArray[np.float64]] = []

    def watch(self, frames: Iterable[StereoFrame]) -> Iterator[StereoFrame]:
        """Pass ``frames`` through, noting the ground-truth position of each that has one."""
        for frame in frames:
            if frame.gt_T_world_cam is not None and len(self._pending) < MAX_PENDING:
                self._pending[frame.t_ns] = np.array(frame.gt_T_world_cam[:3, 3], dtype=float)
            yield frame

    def tracked(self, t_ns: int, T_world_cam: NDArray[np.float64]) -> None:
        """A frame at ``t_ns`` was tracked at pose ``T_world_cam`` (4x4)."""
        gt = self._pending.pop(t_ns, None)
        if gt is not None:
            self._est.append(np.array(T_world_cam[:3, 3], dtype=float))
            self._gt.append(gt)

    def __len__(self) -> int:
        return len(self._est)

    def ate_m(self, with_scale: bool) -> float | None:
        """RMSE (metres) after SE(3) (or Sim(3)) alignment; None with < 3 pairs or no scale."""
        if len(self._est) < 3:
            return None
        est, gt = np.asarray(self._est), np.asarray(self._gt)
        try:
            alignment = umeyama(est, gt, with_scale=with_scale)
        except MetricError:
            return None
        return float(np.sqrt(np.mean(np.sum((alignment.apply(est) - gt) ** 2, axis=1))))

    def summary_line(self, mono: bool) -> str | None:
        """One line for the run's summary, or None when the recording has no ground truth."""
        ate = self.ate_m(with_scale=mono)
        if ate is None:
            return None
        return (
            f"  ground truth: ATE {1000.0 * ate:.1f} mm ({'Sim3' if mono else 'SE3'}-aligned, "
            f"{len(self)} tracked frames; edge-bench ate for the full evaluation)"
        )
