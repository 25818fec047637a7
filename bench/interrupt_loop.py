"""Interrupt ``edge-slam`` at random moments and check that every file it wrote is valid.

``python -m bench.interrupt_loop RECORDING --runs 50 --out DIR [--seed S] [--json FILE]``

Each run replays ``RECORDING`` with ``--record`` (lossless png), ``--trajectory``,
``--outlier-log`` and ``--save-masks`` and gets SIGINT or SIGTERM (chosen at random; sometimes a
second one shortly after, "stop now") at a random moment: one run in five during start-up, the
others up to ``--max-after`` seconds after the first pose was written (so a loaded machine's
slow start-up does not turn every run into a start-up test). Then:

* the trajectory parses (``read_tum``; an empty file is valid: nothing was tracked yet);
* the outlier log reads to its end (a torn last record is allowed and ignored by the reader);
* every saved mask is a whole PNG and no temporary file is left;
* the recording (when it was started) opens and replays; replaying it gives the same poses as
  the interrupted run for the frames both tracked (within ``--tolerance-m``: local mapping runs
  in its own thread, so two replays of one recording differ by micrometres);
* data lost: frames the interrupted run had tracked (trajectory) that the recording lacks.

Prints one line per run and a summary; ``--json`` writes the numbers (BENCHMARKS.md, issue 11).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from edge.errors import EdgeError
from edge.mask.folder import read_mask
from edge.record.outlier_log import OutlierLogReader
from edge.sources.recording import RecordingReader
from edge.trajectory import Trajectory, read_tum


@dataclass
class RunCheck:
    """What one interrupted run left behind and whether it is all valid."""

    run: int
    signal: str
    after_s: float
    returncode: int
    trajectory_poses: int = 0
    outlier_frames: int = 0
    masks: int = 0
    recorded_frames: int | None = None
    lost_frames: int = 0
    max_pose_diff_m: float = 0.0
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def _trajectory(path: Path, check: RunCheck) -> Trajectory | None:
    if not path.exists() or path.stat().st_size == 0:
        return None
    try:
        traj = read_tum(path)
    except EdgeError as exc:
        check.problems.append(f"trajectory: {exc}")
        return None
    check.trajectory_poses = len(traj)
    return traj


def _edge_slam(*args: str) -> list[str]:
    return [sys.executable, "-m", "edge.cli", *args]


def check_outputs(out: Path, check: RunCheck, tolerance_m: float, shape: tuple[int, int]) -> None:
    """Validate every file under ``out`` left by one run; problems go to ``check.problems``."""
    traj = _trajectory(out / "t.txt", check)
    log_path = out / "o.log"
    if log_path.exists():
        try:
            check.outlier_frames = sum(1 for _ in OutlierLogReader(log_path))
        except EdgeError as exc:
            check.problems.append(f"outlier log: {exc}")
    masks = out / "masks"
    if masks.is_dir():
        for p in masks.iterdir():
            if p.name.endswith(".tmp"):
                check.problems.append(f"temporary mask file left: {p.name}")
                continue
            try:
                read_mask(p, shape)
                check.masks += 1
            except EdgeError as exc:
                check.problems.append(f"mask: {exc}")
    rec = out / "rec"
    if not (rec / "recording.yaml").exists():
        if traj is not None:
            check.problems.append("poses were tracked but no recording was started")
        return
    try:
        with RecordingReader(rec) as reader:
            recorded = {int(t) for t in reader.t_ns}
            check.recorded_frames = len(recorded)
    except EdgeError as exc:
        check.problems.append(f"recording: {exc}")
        return
    if traj is None:
        return
    check.lost_frames = sum(int(t) not in recorded for t in traj.t_ns)
    if check.lost_frames:
        check.problems.append(f"{check.lost_frames} tracked frames missing from the recording")
    if not recorded:
        return
    replay = out / "replay.txt"
    subprocess.run(_edge_slam("--replay", str(rec), "--trajectory", str(replay), "--no-publish",
                              "--mask", "none"), check=False, capture_output=True, timeout=600)
    again = _trajectory(replay, RunCheck(check.run, "", 0.0, 0))
    if again is None:
        check.problems.append("the interrupted recording does not replay")
        return
    common, ia, ib = np.intersect1d(traj.t_ns, again.t_ns, return_indices=True)
    if len(common) < min(len(traj), len(again)):
        check.problems.append(f"replay tracked {len(again)} frames, run {len(traj)}; "
                              f"only {len(common)} in common")
    if len(common):
        diff = np.linalg.norm(traj.positions[ia] - again.positions[ib], axis=1)
        check.max_pose_diff_m = float(diff.max())
        if check.max_pose_diff_m > tolerance_m:
            check.problems.append(f"replay poses differ by {check.max_pose_diff_m:.4f} m")


def one_run(recording: Path, out: Path, run: int, rng: random.Random, *, max_after_s: float,
            tolerance_m: float, shape: tuple[int, int]) -> RunCheck:
    """Start, interrupt, check one run in ``out`` (emptied first)."""
    out.mkdir(parents=True, exist_ok=True)
    for p in sorted(out.rglob("*"), reverse=True):
        p.unlink() if p.is_file() else p.rmdir()
    sig = rng.choice([signal.SIGINT, signal.SIGTERM])
    during_startup = rng.random() < 0.2  # 1 run in 5: before the first frame
    after = rng.uniform(0.05, 2.0) if during_startup else rng.uniform(0.0, max_after_s)
    twice = rng.random() < 0.2
    cmd = _edge_slam("--replay", str(recording), "--record", str(out / "rec"),
                     "--record-encoding", "png", "--trajectory", str(out / "t.txt"),
                     "--outlier-log", str(out / "o.log"), "--save-masks", str(out / "masks"),
                     "--no-publish", "--mask", "none")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    t0 = time.monotonic()
    if not during_startup:  # the moment counts from the first pose written
        traj = out / "t.txt"
        while (proc.poll() is None and time.monotonic() - t0 < 300
               and not (traj.exists() and traj.stat().st_size > 0)):
            time.sleep(0.02)
    time.sleep(after)
    after = time.monotonic() - t0
    if proc.poll() is None:
        proc.send_signal(sig)
        if twice:
            time.sleep(rng.uniform(0.0, 0.3))
            if proc.poll() is None:
                proc.send_signal(sig)
    try:
        rc = proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        rc = proc.wait()
        check = RunCheck(run, sig.name + (" x2" if twice else ""), after, rc)
        check.problems.append("did not stop within 60 s of the signal")
        return check
    check = RunCheck(run, sig.name + (" x2" if twice else ""), round(after, 3), rc)
    check_outputs(out, check, tolerance_m, shape)
    return check


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.interrupt_loop", description=__doc__)
    p.add_argument("recording", type=Path)
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--seed", type=int, default=11)
    p.add_argument("--max-after", type=float, default=6.0, metavar="S",
                   help="latest moment of the signal, seconds after the first pose (4 runs in "
                        "5; the fifth gets it during start-up)")
    p.add_argument("--tolerance-m", type=float, default=0.005)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    rng = random.Random(args.seed)
    with RecordingReader(args.recording) as r:
        shape = (r.height, r.width)
    checks = []
    for k in range(args.runs):
        c = one_run(args.recording, args.out / "run", k, rng, max_after_s=args.max_after,
                    tolerance_m=args.tolerance_m, shape=shape)
        checks.append(c)
        print(f"run {k:3d} {c.signal:<10} at {c.after_s:5.2f} s: exit {c.returncode:4d}, "
              f"{c.trajectory_poses:3d} poses, {c.outlier_frames:3d} log frames, {c.masks:3d} "
              f"masks, recorded {c.recorded_frames}, lost {c.lost_frames}, replay diff "
              f"{c.max_pose_diff_m * 1000:.3f} mm {'ok' if c.ok else c.problems}", flush=True)
    survived = sum(c.ok for c in checks)
    lost = sum(c.lost_frames for c in checks)
    print(f"{survived} / {len(checks)} runs left only valid files; {lost} tracked frames lost; "
          f"max replay difference {max(c.max_pose_diff_m for c in checks) * 1000:.3f} mm")
    if args.json is not None:
        args.json.write_text(json.dumps([asdict(c) for c in checks], indent=1))
    return 0 if survived == len(checks) else 1


if __name__ == "__main__":
    sys.exit(main())
