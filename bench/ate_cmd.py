"""``edge-bench ate GT.txt EST.txt``: the ATE RMSE of one estimate, for users who want the number.

stdout holds exactly one line, the RMSE in metres with 10 significant digits (``evo_ape``'s
``rmse``), so scripts can read it with ``float(...)``; a human-readable second line (matched pose
count, alignment, scale) goes to stderr. Bad files end in one ``edge-bench: error: FILE: ...`` line
and exit status 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from bench.metrics import (
    ALIGN_CHOICES,
    DEFAULT_MAX_DIFF_S,
    DEFAULT_MIN_POSES,
    AteResult,
    MetricError,
    ate_rmse,
)
from edge.errors import TrajectoryError
from edge.trajectory import read_tum

log = logging.getLogger(__name__)


def compute_ate(
    gt_path: Path,
    est_path: Path,
    align: str = "se3",
    max_diff_s: float = DEFAULT_MAX_DIFF_S,
    min_poses: int = DEFAULT_MIN_POSES,
) -> AteResult:
    """Read two TUM files and return :func:`bench.metrics.ate_rmse`.

    Raises :class:`TrajectoryError` naming the file at fault: a missing/empty/malformed file, or
    the estimate when no (or too few) poses associate with the ground truth, or the ground truth
    when it does not move and Sim(3) is asked for.
    """
    gt = read_tum(gt_path)
    est = read_tum(est_path)
    try:
        return ate_rmse(gt, est, align=align, max_diff_s=max_diff_s, min_poses=min_poses)
    except MetricError as exc:
        blame = gt_path if exc.subject == "gt" else est_path
        raise TrajectoryError(blame, f"{exc} (ground truth {gt_path})") from None


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def register(subparsers: Any) -> None:
    """Add the ``ate`` subcommand to ``edge-bench``'s subparsers."""
    p = subparsers.add_parser(
        "ate",
        help="ATE RMSE (m) of a TUM estimate against a TUM ground truth, like evo_ape",
        description="Associate poses by timestamp, align (Umeyama), print the ATE RMSE in metres "
        "on stdout; matched pose count on stderr.",
    )
    p.add_argument("gt", type=Path, metavar="GT.txt", help="ground truth, TUM format")
    p.add_argument("est", type=Path, metavar="EST.txt", help="estimate, TUM format")
    p.add_argument(
        "--align",
        choices=ALIGN_CHOICES,
        default="se3",
        help="se3 (stereo, evo_ape -a), sim3 (monocular, evo_ape -as) or none (default: se3)",
    )
    p.add_argument(
        "--max-diff",
        type=_positive_float,
        default=DEFAULT_MAX_DIFF_S,
        metavar="S",
        help=f"max timestamp difference to associate, seconds (default: {DEFAULT_MAX_DIFF_S})",
    )
    p.add_argument(
        "--min-poses",
        type=int,
        default=DEFAULT_MIN_POSES,
        metavar="N",
        help=f"fewest associated poses for a valid ATE (default: {DEFAULT_MIN_POSES})",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    result = compute_ate(args.gt, args.est, args.align, args.max_diff, args.min_poses)
    print(f"{result.rmse_m:.10g}")
    sys.stdout.flush()
    note = " (ground truth does not move)" if result.degenerate else ""
    print(
        f"matched {result.n_matched} poses within {args.max_diff:g} s, align {args.align}, "
        f"scale {result.alignment.scale:.6g}{note}",
        file=sys.stderr,
    )
    return 0
