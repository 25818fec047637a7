"""A live camera faster than the runtime: frames dropped and counted, latency, what waits.

``python -m bench.live_drops RECORDING [--rate 30] [--frames 600] [--busy] [--mask SPEC]
[--frontend-processes N]``

No camera needed: :class:`PacedCamera` plays a recording's frames at ``--rate`` Hz, stamped with
the host's monotonic clock when they "arrive", like a camera that does not wait for anyone. It goes
through :class:`edge.sources.newest.NewestFrames` (as ``--camera`` does) into
``EdgeRuntime.process_stream(source, 0)`` (no read-ahead, as for cameras; ``--mask``, default
none; front-end processes as ``edge-slam``'s ``auto`` unless ``--frontend-processes``). ``--busy``
starts a process that keeps one core busy meanwhile (issue 11's load case). Prints one JSON line:
frames produced, processed and dropped (``produced == processed + dropped``), the latency from a
frame's arrival to its pose (median, p95, max, ms) and the most frames ever waiting.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from edge.calib.io import StereoRectification
from edge.calib.rectify import Rectifier
from edge.features.frontend_pool import auto_frontend_processes
from edge.mask.select import open_mask
from edge.runtime import EdgeRuntime, RuntimeConfig
from edge.sources.base import StereoSource
from edge.sources.newest import NewestFrames
from edge.sources.replay import open_replay
from edge.types import StereoCalibration, StereoFrame


class PacedCamera(StereoSource):
    """``n`` frames of ``recording`` (cycled), one every ``1 / rate_hz`` s, host-stamped."""

    def __init__(self, recording: Path, n: int, rate_hz: float) -> None:
        self._rec = open_replay(recording, masks=False)
        self._n = n
        self.rate_hz = rate_hz
        self.produced_t_ns: list[int] = []

    @property
    def calibration(self) -> StereoCalibration:
        return self._rec.calibration

    @property
    def rectification(self) -> StereoRectification | None:
        return self._rec.rectification

    def __iter__(self) -> Iterator[StereoFrame]:
        frames = [self._rec[i] for i in range(min(self._n, len(self._rec)))]
        period = 1.0 / self.rate_hz
        for i in range(self._n):
            time.sleep(period)
            t_ns = time.monotonic_ns()
            self.produced_t_ns.append(t_ns)
            f = frames[i % len(frames)]
            yield StereoFrame(index=i, t_ns=t_ns, left=f.left, right=f.right)

    def close(self) -> None:
        self._rec.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.live_drops", description=__doc__)
    p.add_argument("recording", type=Path)
    p.add_argument("--rate", type=float, default=30.0, help="camera rate, Hz")
    p.add_argument("--frames", type=int, default=600)
    p.add_argument("--busy", action="store_true", help="keep one core busy meanwhile")
    p.add_argument("--mask", default="none", metavar="SPEC", help="an edge-slam --mask")
    p.add_argument("--frontend-processes", type=int, default=auto_frontend_processes(),
                   help="front-end worker processes (default: edge-slam's auto, %(default)s)")
    args = p.parse_args(argv)
    hog = (subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.busy
           else None)
    try:
        src = NewestFrames(PacedCamera(args.recording, args.frames, args.rate))
        rect = Rectifier(src.calibration, src.rectification)
        masks = open_mask(args.mask, recording=None, camera=rect.camera)
        rt = EdgeRuntime(rect, masks.provider,
                         RuntimeConfig(fps=args.rate, model_id=masks.model_id,
                                       frontend_processes=args.frontend_processes))
        latency_ms: list[float] = []
        waiting = 0
        try:
            for r in rt.process_stream(src, 0):
                latency_ms.append((time.monotonic_ns() - r.t_ns) / 1e6)
                waiting = max(waiting, src.waiting)
        finally:
            rt.close()
            src.close()
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    lat = np.array(latency_ms)
    print(json.dumps({
        "rate_hz": args.rate, "busy": args.busy, "mask": masks.model_id,
        "frontend_processes": args.frontend_processes, "produced": src.produced,
        "processed": len(lat), "dropped": src.dropped,
        "latency_ms": {"median": round(float(np.median(lat)), 1),
                       "p95": round(float(np.percentile(lat, 95)), 1),
                       "max": round(float(lat.max()), 1)},
        "max_waiting": waiting,
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
