"""``edge-slam --replay DIR``: the runtime's command line.

For now the pipeline is: parse arguments → open the source → for each frame the named steps
``read`` and ``rectify`` → a summary (frames, frames/s, ms per step). The SLAM, the mask network
and publishing are not integrated yet, and the command says so; ``--trajectory`` is refused
until there are poses to write.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from tqdm import tqdm

from edge.calib.rectify import Rectifier
from edge.cli_util import run_with_error_boundary, setup_logging
from edge.errors import InputError
from edge.sources.replay import ReplaySource, open_replay, replay_kind
from edge.types import StereoFrame

PROG = "edge-slam"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description="Stereo SLAM runtime (for now: replay and rectify frames).",
        epilog="'edge-slam listen --help' for the subscriber.")
    p.add_argument("--replay", type=Path, metavar="DIR", required=True,
                   help="a native recording or a EuRoC ASL folder")
    p.add_argument("--max-frames", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--loop", action="store_true", help="start again at the end (Ctrl-C stops)")
    p.add_argument("--no-publish", action="store_true", help="do not publish over Zenoh")
    p.add_argument("--trajectory", type=Path, metavar="OUT", help="write the TUM trajectory")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    return p


class StageClock:
    """Accumulated wall time per named step, and how the run went."""

    def __init__(self, *names: str) -> None:
        self.seconds = dict.fromkeys(names, 0.0)
        self.frames = 0
        self.elapsed = 0.0
        self.interrupted = False

    def add(self, name: str, since: float) -> float:
        now = time.perf_counter()
        self.seconds[name] += now - since
        return now


def timed_frames(source: ReplaySource, clock: StageClock, loop: bool) -> Iterator[StereoFrame]:
    """The source's frames (again and again with ``loop``), timing each read as ``read``."""
    while True:
        it = iter(source)
        while True:
            t0 = time.perf_counter()
            frame = next(it, None)
            clock.add("read", t0)
            if frame is None:
                break
            yield frame
        if not loop or len(source) == 0:
            return


def summary(path: Path, kind: str, source: ReplaySource, rectifier: Rectifier,
            clock: StageClock) -> str:
    """What the user reads at the end: frames, frames/s, ms per step, what is not done yet."""
    cal = source.calibration
    n, elapsed = clock.frames, clock.elapsed
    lines = [
        f"{'interrupted after' if clock.interrupted else 'replayed'} {n} frames from {path} "
        f"({kind}, {cal.left.width}x{cal.left.height}, "
        f"{'already rectified' if rectifier.is_identity else 'rectified here'}) in "
        f"{elapsed:.2f} s: {n / elapsed if elapsed > 0 else 0.0:.1f} frames/s",
    ]
    for name, seconds in clock.seconds.items():
        lines.append(f"  {name:<8} {1000.0 * seconds / max(n, 1):8.2f} ms/frame")
    lines.append("SLAM is not integrated yet: no poses were estimated, nothing was published.")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if args.trajectory is not None:
        raise InputError(args.trajectory, "--trajectory needs the SLAM, which is not integrated "
                         "yet; nothing to write")
    if args.max_frames is not None and args.max_frames <= 0:
        raise InputError(None, f"--max-frames must be positive, got {args.max_frames}")
    kind = replay_kind(args.replay)
    with open_replay(args.replay) as source:
        rectifier = Rectifier(source.calibration, source.rectification)
        clock = StageClock("read", "rectify")
        total = args.max_frames if args.loop else min(len(source), args.max_frames or len(source))
        start = time.perf_counter()
        try:
            with tqdm(total=total, unit=" frames", mininterval=0.5, file=sys.stderr) as bar:
                for frame in timed_frames(source, clock, args.loop):
                    t = time.perf_counter()
                    rectifier.rectify(frame)
                    clock.add("rectify", t)
                    clock.frames += 1
                    bar.update(1)
                    if args.max_frames is not None and clock.frames >= args.max_frames:
                        break
        except KeyboardInterrupt:
            clock.interrupted = True
        clock.elapsed = time.perf_counter() - start
        print(summary(args.replay, kind, source, rectifier, clock))
    return 130 if clock.interrupted else 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_with_error_boundary(lambda: run(args), PROG)


if __name__ == "__main__":
    sys.exit(main())
