"""Least-squares alignment of two point sets (Umeyama), shared by the runtime and the bench.

The runtime uses it to report the ATE against a recording's ground truth in its summary;
``bench.metrics`` builds the paper's metrics on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from edge.errors import EdgeError

#: A point set whose RMS spread is below this (metres) does not move.
STATIC_SPREAD_M = 1e-6


class MetricError(EdgeError):
    """A metric cannot be computed from the given poses (one line; callers add the file name).

    ``subject`` says which input is at fault: ``"est"`` (the default) or ``"gt"``.
    """

    def __init__(self, message: str, subject: Literal["est", "gt"] = "est") -> None:
        super().__init__(message)
        self.subject = subject


@dataclass(frozen=True)
class Alignment:
    """``dst ≈ scale * R @ src + t``: ``R`` ``(3, 3)`` rotation, ``t`` ``(3,)`` metres."""

    R: NDArray[np.float64]
    t: NDArray[np.float64]
    scale: float = 1.0

    def apply(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Transform ``(n, 3)`` points; returns a new ``(n, 3)`` array."""
        return self.scale * (np.asarray(points, dtype=np.float64) @ self.R.T) + self.t

    @staticmethod
    def identity() -> Alignment:
        return Alignment(np.eye(3), np.zeros(3), 1.0)


def umeyama(src: NDArray[np.float64], dst: NDArray[np.float64], with_scale: bool) -> Alignment:
    """Least-squares ``dst ≈ s R src + t`` of two ``(n, 3)`` point sets (Umeyama, PAMI 1991).

    ``R`` is the rotation maximising ``trace(R^T Σ)`` with ``Σ = cov(dst, src)`` (reflection
    excluded), ``s = trace(D S) / var(src)`` when ``with_scale`` else 1, ``t = μ_dst - s R μ_src``.
    Where ``dst`` does not move (a static camera) or moves along a line, ``R`` is not unique but
    every choice leaves the same residual, so the SE(3) RMSE stays well defined; Sim(3) raises
    :class:`MetricError` when either set does not move, because the scale is then undefined.
    """
    x = np.asarray(src, dtype=np.float64).reshape(-1, 3)
    y = np.asarray(dst, dtype=np.float64).reshape(-1, 3)
    if x.shape != y.shape or x.shape[0] == 0:
        raise MetricError(f"cannot align {x.shape[0]} onto {y.shape[0]} points")
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    var_x = float(np.sum(xc * xc)) / x.shape[0]
    var_y = float(np.sum(yc * yc)) / y.shape[0]
    if with_scale and var_y <= STATIC_SPREAD_M**2:
        raise MetricError(
            "the ground truth does not move: Sim(3) scale is undefined (use se3)", "gt"
        )
    if with_scale and var_x <= STATIC_SPREAD_M**2:
        raise MetricError("the estimate does not move: Sim(3) scale is undefined")
    cov = yc.T @ xc / x.shape[0]
    U, D, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0.0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    scale = float(np.trace(np.diag(D) @ S) / var_x) if with_scale else 1.0
    return Alignment(R, my - scale * (R @ mx), scale)
