"""The ATE of a run against the recording's own ground truth, for the runtime's summary.

A replayed recording that carries ground-truth poses (the synthetic samples, EuRoC) lets the
runtime tell the user at once how far its trajectory is from the truth. ``edge-bench ate`` and
``edge-bench run`` remain the full evaluation (timestamp association, penalties, success).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np
from numpy.typing import NDArray

from edge.alignment import MetricError, Moments, umeyama_from_moments
from edge.types import StereoFrame

#: Ground-truth positions kept for frames not yet tracked, oldest dropped first (a frame is
#: reported tracked at most a few dozen frames after it was read: monocular initialisation).
MAX_PENDING = 1024


class GroundTruthTally:
    """Pairs the positions of tracked frames with their frames' ground truth.

    Memory is bounded for runs of any length (``--loop``): the pairs are not kept, only their
    running first and second moments, which is all the Umeyama alignment and the RMSE after
    it need (:class:`edge.alignment.Moments`). Sums are taken relative to the first pair, so
    that a trajectory far from the origin loses no precision.
    """

    def __init__(self) -> None:
        self._pending: dict[int, NDArray[np.float64]] = {}
        self._n = 0
        self._x0 = np.zeros(3)
        self._y0 = np.zeros(3)
        self._sx = np.zeros(3)
        self._sy = np.zeros(3)
        self._sxx = 0.0
        self._syy = 0.0
        self._syx = np.zeros((3, 3))

    def watch(self, frames: Iterable[StereoFrame]) -> Iterator[StereoFrame]:
        """Pass ``frames`` through, noting the ground-truth position of each that has one."""
        for frame in frames:
            if frame.gt_T_world_cam is not None:
                if len(self._pending) >= MAX_PENDING:
                    del self._pending[next(iter(self._pending))]
                self._pending[frame.t_ns] = np.array(frame.gt_T_world_cam[:3, 3], dtype=float)
            yield frame

    def tracked(self, t_ns: int, T_world_cam: NDArray[np.float64]) -> None:
        """A frame at ``t_ns`` was tracked at pose ``T_world_cam`` (4x4)."""
        gt = self._pending.pop(t_ns, None)
        if gt is None:
            return
        est = np.array(T_world_cam[:3, 3], dtype=float)
        if self._n == 0:
            self._x0, self._y0 = est, gt
        dx, dy = est - self._x0, gt - self._y0
        self._n += 1
        self._sx += dx
        self._sy += dy
        self._sxx += float(dx @ dx)
        self._syy += float(dy @ dy)
        self._syx += np.outer(dy, dx)

    def __len__(self) -> int:
        return self._n

    def moments(self) -> Moments | None:
        """The moments of the (estimate, ground truth) position pairs so far; None if none."""
        n = self._n
        if n == 0:
            return None
        mx, my = self._sx / n, self._sy / n
        return Moments(
            n, self._x0 + mx, self._y0 + my, max(self._sxx / n - float(mx @ mx), 0.0),
            max(self._syy / n - float(my @ my), 0.0), self._syx / n - np.outer(my, mx),
        )

    def ate_m(self, with_scale: bool) -> float | None:
        """RMSE (metres) after SE(3) (or Sim(3)) alignment; None with < 3 pairs or no scale."""
        m = self.moments()
        if m is None or m.n < 3:
            return None
        try:
            alignment = umeyama_from_moments(m, with_scale=with_scale)
        except MetricError:
            return None
        return m.rmse(alignment)

    def summary_line(self, mono: bool) -> str | None:
        """One line for the run's summary, or None when the recording has no ground truth."""
        ate = self.ate_m(with_scale=mono)
        if ate is None:
            return None
        return (
            f"  ground truth: ATE {1000.0 * ate:.1f} mm ({'Sim3' if mono else 'SE3'}-aligned, "
            f"{len(self)} tracked frames; edge-bench ate for the full evaluation)"
        )
