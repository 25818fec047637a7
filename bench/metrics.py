"""The paper's trajectory metrics, as pure numpy functions.

How the paper's definitions are read here (Bojko et al., "Learning to Segment Dynamic Objects
using SLAM Outliers"):

* **ATE RMSE** — estimated and ground-truth poses are associated by timestamp (nearest within
  ``max_diff``, 0.01 s as evo, one-to-one), the estimated positions are aligned onto the ground
  truth with Umeyama's least-squares transform (SE(3) for stereo, Sim(3) with scale for
  monocular, or none), and the RMSE of the remaining translation differences is reported in metres.
  This equals ``evo_ape tum GT EST -a`` (``-as`` for Sim(3)); see :func:`associate` for the one
  case where evo (which may pair two poses with one) differs.
* **Tracking rate** — tracked frames / frames in the sequence (the sequence's own frame count).
* **Path length** — sum of the distances between consecutive positions.
* **Penalized ATE RMSE** — an invalid ATE (no trajectory, too few associated poses, failed run) is
  replaced by ``(1 + tau) * max`` of the valid ATEs of the *other* methods on that sequence.
* **Success** — ATE known, ATE < ``l_max`` and tracking rate ≥ ``r_gt - 0.15``; on a static-camera
  sequence the ATE test is replaced by "no fake motion" (see :func:`run_succeeds`).

Per sequence, over a method's N runs (the paper uses 10): the ATE is the median over the valid
runs (with the count of valid runs beside it), the tracking rate the median over all runs, the
Penalized ATE the median over all runs after each invalid run took the penalty (computed from the
other methods' median ATEs), and the success rate the fraction of runs that succeeded.

Every function takes arrays or plain numbers; nothing here reads files or knows about the suite.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from edge.alignment import STATIC_SPREAD_M, Alignment, MetricError, umeyama
from edge.trajectory import Trajectory

log = logging.getLogger(__name__)

Align = Literal["se3", "sim3", "none"]
ALIGN_CHOICES: tuple[str, ...] = ("se3", "sim3", "none")

DEFAULT_MAX_DIFF_S = 0.01
DEFAULT_MIN_POSES = 3
L_MAX_M = 0.10
TAU = 0.10
TRACKING_MARGIN = 0.15


@dataclass(frozen=True)
class AteResult:
    """Result of :func:`ate_rmse`.

    ``idx_gt``/``idx_est``: ``(n,)`` int64 indices of the associated poses; ``errors_m``: ``(n,)``
    translation error of each pair after alignment; ``alignment`` maps the estimate onto the
    ground truth; ``degenerate`` is true when the ground truth does not move (see :func:`umeyama`).
    """

    rmse_m: float
    idx_gt: NDArray[np.int64]
    idx_est: NDArray[np.int64]
    errors_m: NDArray[np.float64]
    alignment: Alignment
    degenerate: bool = False

    @property
    def n_matched(self) -> int:
        return int(self.idx_gt.shape[0])


def associate(
    t_ref_ns: NDArray[np.int64], t_est_ns: NDArray[np.int64], max_diff_ns: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """One-to-one nearest-timestamp association of two strictly increasing ``(n,)`` int64 arrays.

    As evo: every stamp of the *shorter* list (the estimate on a tie) takes the nearest stamp of
    the longer one (the earlier on a tie) if ``|dt| <= max_diff_ns``. Unlike evo, a stamp of the
    longer list is used at most once: where two stamps chose it, the closer one keeps it (the
    earlier on a tie) and the other stays unmatched. For stamps spaced more than ``2 * max_diff``
    apart the two rules agree. Returns ``(idx_ref, idx_est)``, increasing.
    """
    t_ref = np.asarray(t_ref_ns, dtype=np.int64)
    t_est = np.asarray(t_est_ns, dtype=np.int64)
    empty = np.zeros(0, dtype=np.int64)
    if t_ref.size == 0 or t_est.size == 0:
        return empty, empty.copy()
    est_is_short = t_est.size <= t_ref.size
    short, long_ = (t_est, t_ref) if est_is_short else (t_ref, t_est)
    hi = np.clip(np.searchsorted(long_, short, side="right"), 0, long_.size - 1)
    lo = np.clip(hi - 1, 0, long_.size - 1)
    d_hi = np.abs(long_[hi] - short)
    d_lo = np.abs(short - long_[lo])
    pick = np.where(d_lo <= d_hi, lo, hi)
    diff = np.minimum(d_lo, d_hi)
    ok = np.flatnonzero(diff <= max_diff_ns)
    # one-to-one: per long index keep the closest short stamp (stable sort: the earlier on a tie)
    order = ok[np.lexsort((ok, diff[ok], pick[ok]))]
    first = np.ones(order.size, dtype=bool)
    first[1:] = pick[order][1:] != pick[order][:-1]
    keep = np.sort(order[first])
    idx_short, idx_long = keep.astype(np.int64), pick[keep].astype(np.int64)
    return (idx_long, idx_short) if est_is_short else (idx_short, idx_long)


def ate_rmse(
    gt: Trajectory,
    est: Trajectory,
    align: str = "se3",
    max_diff_s: float = DEFAULT_MAX_DIFF_S,
    min_poses: int = DEFAULT_MIN_POSES,
) -> AteResult:
    """ATE RMSE (metres) of ``est`` against ``gt``; raises :class:`MetricError` when undefined.

    ``align``: ``"se3"``, ``"sim3"`` or ``"none"``. Fewer than ``min_poses`` associated poses
    (at least 1, at least 3 for an alignment) makes the ATE undefined.
    """
    if align not in ALIGN_CHOICES:
        raise MetricError(f"unknown alignment {align!r} (choose from {', '.join(ALIGN_CHOICES)})")
    max_diff_ns = round(max_diff_s * 1e9)
    idx_gt, idx_est = associate(gt.t_ns, est.t_ns, max_diff_ns)
    need = max(min_poses, 1 if align == "none" else 3)
    if idx_gt.size == 0:
        raise MetricError(f"no pose is within {max_diff_s:g} s of a ground-truth pose")
    if idx_gt.size < need:
        raise MetricError(
            f"only {idx_gt.size} poses associated within {max_diff_s:g} s, need at least {need}"
        )
    p_gt = gt.positions[idx_gt]
    p_est = est.positions[idx_est]
    spread_gt = float(np.sqrt(np.mean(np.sum((p_gt - p_gt.mean(axis=0)) ** 2, axis=1))))
    degenerate = spread_gt <= STATIC_SPREAD_M
    if align == "none":
        alignment = Alignment.identity()
    else:
        alignment = umeyama(p_est, p_gt, with_scale=align == "sim3")
    errors = np.linalg.norm(p_gt - alignment.apply(p_est), axis=1)
    rmse = float(np.sqrt(np.mean(errors**2)))
    return AteResult(rmse, idx_gt, idx_est, errors, alignment, degenerate)


def path_length(positions: NDArray[np.float64]) -> float:
    """Sum of the distances between consecutive ``(n, 3)`` positions (0 for n < 2), metres."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


def max_displacement(positions: NDArray[np.float64]) -> float:
    """Largest distance of any ``(n, 3)`` position from the first one (0 for n == 0), metres."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    return float(np.max(np.linalg.norm(p - p[0], axis=1))) if len(p) else 0.0


def count_tracked(
    t_frames_ns: NDArray[np.int64], t_traj_ns: NDArray[np.int64], max_diff_ns: int
) -> int:
    """How many of the sequence's frames have a pose (one-to-one association)."""
    return int(associate(t_frames_ns, t_traj_ns, max_diff_ns)[0].size)


def tracking_rate(n_tracked: int, n_frames: int) -> float:
    """``n_tracked / n_frames`` of the sequence, clipped to [0, 1]; ``n_frames`` must be > 0."""
    if n_frames <= 0:
        raise MetricError(f"a sequence needs at least one frame, got {n_frames}")
    return min(max(n_tracked / n_frames, 0.0), 1.0)


def run_succeeds(
    ate_m: float | None,
    rate: float,
    r_gt: float,
    *,
    static_camera: bool = False,
    max_displacement_m: float | None = None,
    l_max_m: float = L_MAX_M,
    margin: float = TRACKING_MARGIN,
) -> bool:
    """Whether one run succeeds.

    Moving camera: ``ate_m`` known, ``ate_m < l_max_m`` and ``rate >= r_gt - margin``.
    Static camera: alignment to a ground truth that does not move is degenerate (any rotation
    fits, and Sim(3) would shrink the estimate to a point), so "no fake motion" is judged on the
    estimate itself: the ATE must still be known (a valid trajectory with enough associated
    poses), the tracking-rate test is the same, and the estimate's largest displacement from its
    first pose must stay below ``l_max_m``. The displacement is used rather than the path length,
    which grows with per-frame jitter over a long sequence even when the estimate stays put.
    """
    if ate_m is None or not np.isfinite(ate_m) or rate < r_gt - margin:
        return False
    if static_camera:
        return max_displacement_m is not None and max_displacement_m < l_max_m
    return ate_m < l_max_m


def median_or_none(values: Sequence[float | None]) -> float | None:
    """Median of the known values (``None`` entries are left out); ``None`` when none is known."""
    known = [float(v) for v in values if v is not None and np.isfinite(v)]
    return float(np.median(known)) if known else None


def success_rate(flags: Sequence[bool]) -> float | None:
    """Fraction of runs that succeeded; ``None`` for no runs."""
    return float(np.mean(flags)) if len(flags) else None


def penalty_ate(
    median_ate_by_method: Mapping[str, float | None], method: str, tau: float = TAU
) -> float | None:
    """``(1 + tau) * max`` of the other methods' known ATEs on one sequence (``None`` if none)."""
    others = [v for m, v in median_ate_by_method.items() if m != method and v is not None]
    return (1.0 + tau) * max(others) if others else None


def penalized_ates(
    run_ates_by_method: Mapping[str, Sequence[float | None]], tau: float = TAU
) -> dict[str, float | None]:
    """Penalized ATE RMSE of every method on one sequence.

    ``run_ates_by_method``: method -> the ATE of each of its runs (``None`` = invalid run).
    Each method's ATE on the sequence is the median over its valid runs; every invalid run of a
    method is replaced by :func:`penalty_ate` of the others' sequence ATEs, and the method's
    penalized ATE is the median over all its runs. ``None`` where a run is invalid and no other
    method has a valid ATE on the sequence (nothing to penalize with), or for no runs.
    """
    medians = {m: median_or_none(v) for m, v in run_ates_by_method.items()}
    out: dict[str, float | None] = {}
    for method, ates in run_ates_by_method.items():
        penalty = penalty_ate(medians, method, tau)
        filled = [a if a is not None else penalty for a in ates]
        if not filled or any(a is None for a in filled):
            out[method] = None
        else:
            out[method] = float(np.median([float(a) for a in filled if a is not None]))
    return out
