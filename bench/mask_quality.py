"""Mask quality per sequence: IoU with the ground-truth dynamic mask and false-positive area.

    python -m bench.mask_quality SEQ... [--mask lk --mask model ...] [--json OUT.json]

Each ``--mask`` is what ``edge-slam --mask`` takes (``lk``, ``model``, ``FILE.onnx``, ``gt``,
``DIR``); the provider sees the rectified left images in order, as in the runtime. Per sequence
and mask:

* **IoU**: sum over frames of ``|mask & gt|`` over sum of ``|mask | gt|``, on the frames whose
  ground truth marks something (the object is visible; it is marked whether it moves or not);
* **IoU moving**: the same on the frames where the object moves (``recording.yaml``'s
  ``metadata.scene.moving``); a flow method can only see those;
* **FP area**: mean over all frames of the fraction of the image marked dynamic that the ground
  truth calls static.

Prints a Markdown table; ``--json`` also writes the numbers.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import yaml

from edge.calib.rectify import Rectifier
from edge.cli_util import run_with_error_boundary, setup_logging
from edge.errors import RecordingError
from edge.mask.select import open_mask
from edge.sources.replay import open_replay

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MaskQuality:
    """The numbers of one mask on one sequence."""

    sequence: str
    mask: str
    model_id: str
    frames: int
    iou: float | None
    iou_moving: float | None
    fp_area: float
    ms_per_frame: float


def _moving_flags(seq: Path, n: int) -> list[bool]:
    try:
        meta = yaml.safe_load((seq / "recording.yaml").read_text())
        moving = meta["metadata"]["scene"]["moving"]
        return [bool(v) for v in moving][:n]
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return [False] * n


def measure(seq: Path, spec: str, precision: str = "auto", margin: float = 0.0) -> MaskQuality:
    """Run mask ``spec`` over ``seq`` and compare every frame with its ground-truth mask (the
    provider's own masks: ``margin`` 0 and a network's own threshold, not the stereo SLAM's
    defaults for networks)."""
    import time

    with open_replay(seq) as src:
        rect = Rectifier(src.calibration, src.rectification)
        choice = open_mask(spec, recording=seq, camera=rect.camera, precision=precision,
                           margin=margin)
        inter = union = inter_mv = union_mv = 0
        fp: list[float] = []
        n = 0
        spent = 0.0
        frames = list(src)
        moving = _moving_flags(seq, len(frames))
        moving += [False] * (len(frames) - len(moving))
        for frame, mv in zip(frames, moving, strict=True):
            r = rect.rectify(frame)
            if r.gt_mask is None:
                raise RecordingError(seq, "has no ground-truth masks (masks.bin)")
            t0 = time.perf_counter()
            m = choice.provider.mask_for(r)
            spent += time.perf_counter() - t0
            gt = r.gt_mask
            m = np.zeros_like(gt) if m is None else m
            fp.append(float((m & ~gt).mean()))
            if gt.any():
                i, u = int((m & gt).sum()), int((m | gt).sum())
                inter, union = inter + i, union + u
                if mv:
                    inter_mv, union_mv = inter_mv + i, union_mv + u
            n += 1
    return MaskQuality(
        sequence=seq.name, mask=spec, model_id=choice.model_id, frames=n,
        iou=inter / union if union else None,
        iou_moving=inter_mv / union_mv if union_mv else None,
        fp_area=float(np.mean(fp)) if fp else 0.0,
        ms_per_frame=1e3 * spent / max(n, 1),
    )


def _pct(v: float | None) -> str:
    return "n/a" if v is None else f"{100 * v:.1f}%"


def markdown(rows: list[MaskQuality]) -> str:
    """The table: one row per sequence and mask."""
    lines = ["| Sequence | mask | IoU | IoU (object moving) | FP area | ms/frame |",
             "|---|---|---|---|---|---|"]
    for q in rows:
        lines.append(f"| {q.sequence} | {q.model_id} | {_pct(q.iou)} | {_pct(q.iou_moving)} | "
                     f"{100 * q.fp_area:.2f}% | {q.ms_per_frame:.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.mask_quality", description=__doc__
                                .split("\n\n")[0])
    p.add_argument("sequences", nargs="+", type=Path)
    p.add_argument("--mask", action="append", dest="masks", metavar="SPEC",
                   help="a --mask of edge-slam (repeatable; default: lk)")
    p.add_argument("--mask-precision", default="auto", choices=("auto", "fp32", "int8"))
    p.add_argument("--json", type=Path, help="also write the numbers here")
    args = p.parse_args(argv)
    setup_logging(False)

    def run() -> int:
        rows = [measure(seq, spec, args.mask_precision)
                for seq in args.sequences for spec in (args.masks or ["lk"])]
        print(markdown(rows))
        if args.json is not None:
            args.json.write_text(json.dumps([asdict(r) for r in rows], indent=2) + "\n")
        return 0

    return run_with_error_boundary(run, "mask_quality")


if __name__ == "__main__":
    sys.exit(main())
