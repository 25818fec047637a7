"""Whole-loop speed with and without a mask, measured side by side in one process.

    python -m bench.mask_speed RECORDING [--mask none --mask model ...] [--repeats 3]
                               [--frontend-processes N]

Each repeat runs every ``--mask`` once over the whole recording (read, rectify, mask, ORB,
stereo matching, tracking with the local-mapping thread; nothing published), in turn, so that
load from other jobs hits every mask alike. Prints frames/s per run, the median per mask, and the
ratio of each mask's median wall time to the first mask's (the mask on/off ratio when the first
is ``none``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from edge.calib.rectify import Rectifier
from edge.cli_util import run_with_error_boundary, setup_logging
from edge.features.frontend_pool import auto_frontend_processes
from edge.mask.every import EveryNthMask
from edge.mask.select import open_mask
from edge.runtime import EdgeRuntime, RuntimeConfig
from edge.sources.replay import open_replay


def one_run(recording: Path, spec: str, mono: bool = False,
            max_frames: int | None = None, processes: int = 0) -> tuple[int, float, str]:
    """``(frames, wall seconds, mask id)`` of one whole-loop run (start-up not counted);
    ``processes``: front-end worker processes (0: threads)."""
    spec, every = split_every(spec)
    with open_replay(recording, masks=spec == "gt") as src:
        rect = Rectifier(src.calibration, src.rectification)
        choice = open_mask(spec, recording=recording, camera=rect.camera, every=every, mono=mono)
        rt = EdgeRuntime(rect, choice.provider,
                         RuntimeConfig(mono=mono, fps=float(getattr(src, "rate_hz", 20.0)),
                                       model_id=choice.model_id,
                                       frontend_processes=processes))
        n = 0
        t0 = time.perf_counter()
        try:
            for _ in rt.process_stream(src):
                n += 1
                if max_frames is not None and n >= max_frames:
                    break
        finally:
            rt.close()
        pv = choice.provider
        label = (f"{choice.model_id} every {pv.n}" if isinstance(pv, EveryNthMask)
                 else choice.model_id)
        return n, time.perf_counter() - t0, label


def split_every(spec: str) -> tuple[str, int | None]:
    """``"model@2"`` -> ``("model", 2)`` (edge-slam's ``--mask model --mask-every 2``);
    a spec without ``@N`` gets edge-slam's default for its kind (None)."""
    head, sep, tail = spec.rpartition("@")
    if sep and tail.isdigit():
        return head, int(tail)
    return spec, None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.mask_speed",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("recording", type=Path)
    p.add_argument("--mask", action="append", dest="masks", metavar="SPEC",
                   help="an edge-slam --mask, SPEC@N for --mask-every N (repeatable; "
                        "default: none, model)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--mono", action="store_true")
    p.add_argument("--max-frames", type=int)
    p.add_argument("--frontend-processes", type=int, default=auto_frontend_processes(),
                   help="front-end worker processes, as edge-slam's (default: edge-slam's auto, "
                        "%(default)s here; 0: threads)")
    args = p.parse_args(argv)
    setup_logging(False)
    masks = args.masks or ["none", "model"]

    def run() -> int:
        walls: dict[str, list[float]] = {m: [] for m in masks}
        ids: dict[str, str] = {}
        for r in range(args.repeats):
            for m in masks:
                n, wall, ids[m] = one_run(args.recording, m, args.mono, args.max_frames,
                                          args.frontend_processes)
                walls[m].append(wall)
                print(f"repeat {r}: {ids[m]:<24} {n} frames in {wall:6.2f} s = "
                      f"{n / wall:5.1f} frames/s", flush=True)
        base = float(np.median(walls[masks[0]]))
        print("median:")
        for m in masks:
            med = float(np.median(walls[m]))
            print(f"  {ids[m]:<24} {n / med:5.1f} frames/s   wall ratio to {ids[masks[0]]}: "
                  f"{med / base:.3f}")
        return 0

    return run_with_error_boundary(run, "mask_speed")


if __name__ == "__main__":
    sys.exit(main())
