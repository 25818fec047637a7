"""The map and the process's memory, loop after loop of a replayed recording.

``python -m bench.map_growth RECORDING [--loops 40] [--max-keyframes 200] [--sync-mapping]``

Runs the runtime in this process on ``RECORDING`` looped as ``edge-slam --replay --loop`` does
(no mask, no publishing) and after every pass prints one JSON line: RSS (MiB), keyframes, live map
points, the point table's high-water mark (``size``) and capacity, free rows, keyframes culled
and forgotten at the cap. What a soak's RSS curve is made of (issue 11).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from bench.soak import rss_mb
from edge.calib.rectify import Rectifier
from edge.mask.base import NullMask
from edge.run_cmd import frames_of
from edge.runtime import EdgeRuntime, RuntimeConfig
from edge.sources.replay import open_replay


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.map_growth", description=__doc__)
    p.add_argument("recording", type=Path)
    p.add_argument("--loops", type=int, default=40)
    p.add_argument("--max-keyframes", type=int, default=RuntimeConfig.max_keyframes)
    p.add_argument("--sync-mapping", action="store_true")
    args = p.parse_args(argv)
    with open_replay(args.recording) as src:
        n = len(src)
        rt = EdgeRuntime(Rectifier(src.calibration, src.rectification), NullMask(),
                         RuntimeConfig(fps=float(src.rate_hz or 20.0),
                                       max_keyframes=args.max_keyframes,
                                       threaded_mapping=not args.sync_mapping))
        try:
            stream = rt.process_stream(frames_of(src, True))
            for loop in range(args.loops):
                for _ in range(n):
                    next(stream)
                m, st = rt.map, rt.mapping.stats
                with m.lock:
                    row = {"loop": loop, "rss_mb": round(rss_mb(os.getpid()) or 0.0, 1),
                           "keyframes": len(m.keyframes), "points": m.points.n_alive,
                           "table_size": m.points.size, "capacity": m.points.capacity,
                           "free_rows": m.points.size - m.points.n_alive,
                           "culled": st.keyframes_culled, "forgotten": st.keyframes_forgotten}
                print(json.dumps(row), flush=True)
        finally:
            rt.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
