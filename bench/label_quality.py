"""How good are the SLAM's inlier/outlier labels? Measured against the recordings' GT masks.

The offline trainer learns from the per-match labels of ``edge-slam --outlier-log`` (monocular:
``edge-slam --replay REC --mono --outlier-log X.olog --no-publish``). On a recording with
ground-truth dynamic masks and a known moment the object starts moving, a good labelling has
background matches that are inliers and, once the object moves, object matches that are
outliers. This runs the CLI exactly so (``--runs`` times per recording and mode, as separate
processes) and prints, per phase, the mean per frame of:

* ``obj`` / ``bg``: matches whose keypoint lies on / off the (rectified) GT mask;
* ``obj out%`` / ``bg out%``: the share of those labelled outlier (summed over the phase's
  frames, then divided);
* ``bg out``: background outliers per frame (the false labels the trainer sees most).

Phases: ``before`` (frames before the object's first moving frame), ``first 1 s`` (the
first ``rate_hz`` frames from it) and ``after`` (every frame from it on). Run:
``python -m bench.label_quality recordings/easy_dragon recordings/easy_car --runs 3
[--modes mono,stereo] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from edge.calib.rectify import Rectifier
from edge.record.outlier_log import OutlierLogReader
from edge.sources.recording import RecordingReader

PHASES = ("before", "first 1 s", "after")


@dataclass
class PhaseCounts:
    """Sums over the frames of one phase (of one or several runs)."""

    frames: int = 0
    obj: int = 0
    obj_out: int = 0
    bg: int = 0
    bg_out: int = 0

    def add(self, other: PhaseCounts) -> None:
        for k, v in asdict(other).items():
            setattr(self, k, getattr(self, k) + v)

    def row(self) -> dict[str, float]:
        n = max(self.frames, 1)
        return {
            "obj": self.obj / n,
            "obj_out_pct": 100.0 * self.obj_out / max(self.obj, 1),
            "bg": self.bg / n,
            "bg_out_pct": 100.0 * self.bg_out / max(self.bg, 1),
            "bg_out": self.bg_out / n,
        }


def _masks(recording: Path) -> tuple[dict[int, NDArray[np.bool_]], int, float]:
    """Rectified GT masks by frame index, the first moving frame and the frame rate."""
    reader = RecordingReader(recording)
    scene = reader.metadata.get("scene", {})
    rectifier = Rectifier(reader.calibration, reader.rectification)
    masks: dict[int, NDArray[np.bool_]] = {}
    for i in range(len(reader)):
        f = reader[i]
        if f.gt_mask is not None:
            masks[f.index] = rectifier.rectify_mask(f.gt_mask)
    first = scene.get("first_moving_frame")
    rate = float(reader.rate_hz or 20.0)
    reader.close()
    if first is None:
        raise SystemExit(f"{recording}: recording.yaml has no metadata.scene.first_moving_frame")
    return masks, int(first), rate


def count_log(log_path: Path, masks: dict[int, NDArray[np.bool_]], first_moving: int,
              rate_hz: float) -> dict[str, PhaseCounts]:
    """Per-phase sums of one outlier log against the GT masks (tracked frames only)."""
    out = {p: PhaseCounts() for p in PHASES}
    one_s = round(rate_hz)
    for fr in OutlierLogReader(log_path):
        mask = masks.get(fr.frame_index)
        if fr.state != "ok" or mask is None:
            continue
        xy = np.rint(fr.xy).astype(np.int64)
        h, w = mask.shape
        x = np.clip(xy[:, 0], 0, w - 1)
        y = np.clip(xy[:, 1], 0, h - 1)
        on = mask[y, x]
        outl = ~fr.inlier
        c = PhaseCounts(1, int(on.sum()), int((on & outl).sum()), int((~on).sum()),
                        int((~on & outl).sum()))
        if fr.frame_index < first_moving:
            out["before"].add(c)
        else:
            out["after"].add(c)
            if fr.frame_index < first_moving + one_s:
                out["first 1 s"].add(c)
    return out


def run_slam(recording: Path, mono: bool, log_path: Path) -> None:
    """One ``edge-slam`` process on ``recording`` writing ``log_path``."""
    cmd = [sys.executable, "-m", "edge.cli", "--replay", str(recording), "--no-publish",
           "--outlier-log", str(log_path)] + (["--mono"] if mono else [])
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env={**os.environ})


def measure(recordings: list[Path], modes: list[str], runs: int
            ) -> dict[str, dict[str, dict[str, dict[str, float]]]]:
    """``{mode: {recording name: {phase: row}}}`` summed over ``runs`` runs each."""
    result: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for mode in modes:
            result[mode] = {}
            for rec in recordings:
                masks, first, rate = _masks(rec)
                total = {p: PhaseCounts() for p in PHASES}
                for k in range(runs):
                    log = Path(tmp) / f"{rec.name}_{mode}_{k}.olog"
                    run_slam(rec, mode == "mono", log)
                    for p, c in count_log(log, masks, first, rate).items():
                        total[p].add(c)
                result[mode][rec.name] = {p: total[p].row() | {"frames": total[p].frames / runs}
                                          for p in PHASES}
    return result


def table(result: dict[str, dict[str, dict[str, dict[str, float]]]]) -> str:
    lines = ["| mode | recording | phase | frames | obj | obj out% | bg | bg out% | bg out |",
             "|---|---|---|---|---|---|---|---|---|"]
    for mode, recs in result.items():
        for name, phases in recs.items():
            for p, r in phases.items():
                lines.append(
                    f"| {mode} | {name} | {p} | {r['frames']:.0f} | {r['obj']:.1f} | "
                    f"{r['obj_out_pct']:.1f} | {r['bg']:.1f} | {r['bg_out_pct']:.1f} | "
                    f"{r['bg_out']:.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.label_quality", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recordings", type=Path, nargs="+")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--modes", default="mono,stereo")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    res = measure(args.recordings, args.modes.split(","), args.runs)
    print(table(res))
    if args.json is not None:
        tmp = args.json.with_suffix(".tmp")
        tmp.write_text(json.dumps(res, indent=1), encoding="utf-8")
        tmp.replace(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
