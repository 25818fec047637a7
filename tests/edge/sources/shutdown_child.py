"""A process that records the camera path until SIGTERM/SIGINT (run by test_shutdown.py).

``python -m tests.edge.sources.shutdown_child OUT_DIR``: streams frames from an endless
side-by-side capture through MyntEyeSource into a RecordingWriter and a TUM trajectory, prints
``ready`` after 5 frames, and on the first signal finishes cleanly and prints the count to stderr.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from edge.cli_util import run_with_error_boundary, setup_logging
from edge.record.writer import RecordingWriter
from edge.sources.mynteye import MyntEyeSource
from edge.sources.shutdown import handle_shutdown_signals, until_stopped
from edge.trajectory import TumWriter
from tests.edge.sources.endless_capture import EndlessCapture
from tests.edge.sources.sbs_video import calibration


def run(out: Path) -> int:
    calib = calibration()
    count = 0
    with handle_shutdown_signals() as stop, \
            MyntEyeSource(EndlessCapture(), calib, name="endless", live=True) as source, \
            RecordingWriter(out / "rec", calib, encoding="png") as recorder, \
            TumWriter(out / "traj.txt") as trajectory:
        for frame in until_stopped(source, stop):
            recorder.write(frame)
            pose = np.eye(4)
            pose[0, 3] = 0.01 * frame.index
            trajectory.write(frame.t_ns, pose)
            count += 1
            if count == 5:
                print("ready", flush=True)
    print(f"stopped by {stop.reason} after {count} frames", file=sys.stderr, flush=True)
    return 0


def main() -> int:
    setup_logging()
    out = Path(sys.argv[1])
    return run_with_error_boundary(lambda: run(out), "shutdown_child")


if __name__ == "__main__":
    sys.exit(main())
