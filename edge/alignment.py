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
    return umeyama_from_moments(Moments.of(x, y), with_scale)


@dataclass(frozen=True)
class Moments:
    """First and second moments of ``n`` point pairs: all the Umeyama alignment needs.

    ``mean_src``/``mean_dst`` ``(3,)``; ``var_src``/``var_dst`` the mean squared distance from
    the mean; ``cov`` ``(3, 3)`` = mean of ``(dst - mean_dst)(src - mean_src)^T``. A running
    tally of pose pairs keeps these instead of the poses (bounded memory).
    """

    n: int
    mean_src: NDArray[np.float64]
    mean_dst: NDArray[np.float64]
    var_src: float
    var_dst: float
    cov: NDArray[np.float64]

    @staticmethod
    def of(x: NDArray[np.float64], y: NDArray[np.float64]) -> Moments:
        """Moments of the pairs ``(x[i], y[i])``, ``(n, 3)`` each, ``n >= 1``."""
        mx, my = x.mean(axis=0), y.mean(axis=0)
        xc, yc = x - mx, y - my
        n = x.shape[0]
        return Moments(n, mx, my, float(np.sum(xc * xc)) / n, float(np.sum(yc * yc)) / n,
                       yc.T @ xc / n)

    def rmse(self, alignment: Alignment) -> float:
        """RMS of ``|alignment(src) - dst|`` over the pairs, from the moments alone."""
        R, s = alignment.R, alignment.scale
        d = alignment.apply(self.mean_src[None, :])[0] - self.mean_dst
        ms = s * s * self.var_src + self.var_dst - 2.0 * s * float(np.trace(R.T @ self.cov))
        return float(np.sqrt(max(ms, 0.0) + float(d @ d)))


def umeyama_from_moments(m: Moments, with_scale: bool) -> Alignment:
    """:func:`umeyama` of the point pairs whose :class:`Moments` are ``m``."""
    mx, my, var_x, var_y = m.mean_src, m.mean_dst, m.var_src, m.var_dst
    if with_scale and var_y <= STATIC_SPREAD_M**2:
        raise MetricError(
            "the ground truth does not move: Sim(3) scale is undefined (use se3)", "gt"
        )
    if with_scale and var_x <= STATIC_SPREAD_M**2:
        raise MetricError("the estimate does not move: Sim(3) scale is undefined")
    U, D, Vt = np.linalg.svd(m.cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0.0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    scale = float(np.trace(np.diag(D) @ S) / var_x) if with_scale else 1.0
    return Alignment(R, my - scale * (R @ mx), scale)
