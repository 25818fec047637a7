"""Which frames the object pulls the pose on: matches on the ground-truth object, frame by frame.

    python -m bench.object_pull RECORDING OUTLIER_LOG [--frames A:B] [--top N]

``OUTLIER_LOG`` is ``edge-slam --replay RECORDING ... --outlier-log FILE`` (the run to look
at, with any mask). Per tracked frame it prints how far the camera's position is from its first
tracked one (on a still camera all of that is fake motion), the frame's matches and inliers, and
how many of them lie on the recording's ground-truth dynamic mask (for measuring only: the
SLAM never sees it). The summary lists the frames the camera was displaced most with their
object matches: frames where the pose is pulled by points on the object show object inliers
there, frames pulled by something else do not (BENCHMARKS.md, 2026-12-21, seventh sitting).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from edge.mask.filter import dynamic_at
from edge.record.outlier_log import OutlierLogFrame, OutlierLogReader

BoolMap = NDArray[np.bool_]


@dataclass(frozen=True)
class PullRow:
    """One tracked frame: displacement (m) from the first tracked position, its matches and
    inliers, and those on the ground-truth object."""

    frame: int
    displacement_m: float
    matches: int
    inliers: int
    object_matches: int
    object_inliers: int


def object_pull(frames: Iterable[OutlierLogFrame], gt: Sequence[BoolMap | None]
                ) -> list[PullRow]:
    """A :class:`PullRow` per tracked frame of ``frames`` (frames without a pose are skipped;
    a frame without a ground-truth mask counts no match on the object). A keypoint is on the
    object where the runtime would call it dynamic: :func:`edge.mask.filter.dynamic_at`."""
    rows: list[PullRow] = []
    first: NDArray[np.float64] | None = None
    for f in frames:
        if f.T_world_cam is None:
            continue
        pos = np.asarray(f.T_world_cam[:3, 3], np.float64)
        if first is None:
            first = pos
        g = gt[f.frame_index] if 0 <= f.frame_index < len(gt) else None
        inl = f.inlier
        on = dynamic_at(f.xy, g) if g is not None else np.zeros(inl.shape[0], bool)
        rows.append(PullRow(f.frame_index, float(np.linalg.norm(pos - first)), int(inl.size),
                            int(inl.sum()), int(on.sum()), int((on & inl).sum())))
    return rows


def format_rows(rows: Sequence[PullRow]) -> str:
    """Markdown table of :class:`PullRow` s."""
    lines = ["| frame | displacement | matches | inliers | on the object: matches | inliers |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {r.frame} | {100 * r.displacement_m:.1f} cm | {r.matches} | {r.inliers} | "
              f"{r.object_matches} | {r.object_inliers} |" for r in rows]
    return "\n".join(lines)


def _span(text: str) -> tuple[int, int]:
    try:
        a, b = text.split(":")
        return int(a), int(b)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--frames wants A:B (first, one past last), got "
                                         f"{text!r}") from None


def main(argv: list[str] | None = None) -> int:
    from bench.trainer_eval import ground_truth
    from edge.cli_util import run_with_error_boundary
    from edge.errors import InputError

    ap = argparse.ArgumentParser(prog="python -m bench.object_pull",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("recording", type=Path, help="the recording (with ground-truth masks)")
    ap.add_argument("outlier_log", type=Path, help="edge-slam --outlier-log of a run on it")
    ap.add_argument("--frames", type=_span, help="print only frames A..B-1")
    ap.add_argument("--top", type=int, default=10,
                    help="frames listed in the summary, most displaced first (default 10)")
    args = ap.parse_args(argv)

    def run() -> int:
        gt, _, _ = ground_truth(args.recording)
        frames = OutlierLogReader(args.outlier_log).frames()
        last = max((f.frame_index for f in frames), default=-1)
        if last >= len(gt):
            raise InputError(args.outlier_log, f"has frame {last}, but {args.recording} has "
                                               f"{len(gt)} frames: a log of another recording?")
        rows = object_pull(frames, gt)
        if not rows:
            print(f"{args.outlier_log}: no tracked frame")
            return 1
        shown = rows if args.frames is None else [
            r for r in rows if args.frames[0] <= r.frame < args.frames[1]]
        print(format_rows(shown))
        top = sorted(rows, key=lambda r: -r.displacement_m)[:args.top]
        print(f"\nmost displaced of {len(rows)} tracked frames:")
        print(format_rows(top))
        return 0

    return run_with_error_boundary(run, "python -m bench.object_pull")


if __name__ == "__main__":
    sys.exit(main())
