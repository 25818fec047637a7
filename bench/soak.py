"""Soak: replay in a loop for a long time and watch memory, frame time and the publish queue.

``python -m bench.soak RECORDING --minutes 30 --out DIR [--interval 5]``

Starts ``edge-slam --replay RECORDING --loop`` publishing on a loopback port, subscribes to its
poses and status in this process, and every ``--interval`` seconds samples the runtime's RSS
(``/proc/<pid>/status``), its frame time (1 / the fps its status reports), the publisher's queue
depth (``publish_queue`` in the status) and the poses received. At the end (SIGTERM, a clean
stop) it writes ``DIR/soak.json`` and ``DIR/soak.png`` (three panels over time) and prints the
first-5-minute and last-5-minute medians and a linear trend per hour: flat means the trend is
small against the level. The runtime's own summary (keyframes and map points at the end, keyframes
forgotten at the cap) goes to ``DIR/runtime.txt``. The numbers for BENCHMARKS.md (issue 11).
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from edge.publish.messages import PoseMessage, StatusMessage
from edge.publish.subscribe import subscribe_poses


def rss_mb(pid: int) -> float | None:
    """Resident memory of ``pid`` in MiB (None once it has gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def trend(t_s: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """Medians of the first and last 5 minutes (or fifths) and the least-squares slope per hour."""
    ok = np.isfinite(y)
    t_s, y = t_s[ok], y[ok]
    if len(y) < 3:
        return {"first": float("nan"), "last": float("nan"), "per_hour": float("nan")}
    span = min(300.0, (t_s[-1] - t_s[0]) / 5)
    first = float(np.median(y[t_s <= t_s[0] + span]))
    last = float(np.median(y[t_s >= t_s[-1] - span]))
    slope = float(np.polyfit(t_s, y, 1)[0]) * 3600.0
    return {"first": first, "last": last, "per_hour": slope}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.soak", description=__doc__)
    p.add_argument("recording", type=Path)
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--interval", type=float, default=5.0)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--port", type=int, default=7461)
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    ep = f"tcp/127.0.0.1:{args.port}"
    lock = threading.Lock()
    latest: dict[str, Any] = {"status": None, "poses": 0}

    def on_pose(_m: PoseMessage) -> None:
        with lock:
            latest["poses"] += 1

    def on_status(m: StatusMessage) -> None:
        with lock:
            latest["status"] = m

    cmd = [sys.executable, "-m", "edge.cli", "--replay", str(args.recording), "--loop",
           "--mask", "none", "--device-id", "soak", "--zenoh-listen", ep]
    runtime_out = (args.out / "runtime.txt").open("w")  # its summary: keyframes, map points
    proc = subprocess.Popen(cmd, stdout=runtime_out, stderr=subprocess.DEVNULL)
    sub = subscribe_poses(on_pose, device="soak", connect=[ep], on_status=on_status)
    samples: list[dict[str, Any]] = []
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < args.minutes * 60 and proc.poll() is None:
            time.sleep(args.interval)
            with lock:
                st, poses = latest["status"], latest["poses"]
            samples.append({
                "t_s": round(time.monotonic() - t0, 2), "rss_mb": rss_mb(proc.pid),
                "fps": None if st is None else st.fps,
                "frame_ms": None if st is None or st.fps <= 0 else 1000.0 / st.fps,
                "publish_queue": None if st is None else st.publish_queue,
                "publish_dropped": None if st is None else st.publish_dropped,
                "dropped_frames": None if st is None else st.dropped_frames,
                "poses_received": poses, "missed": sub.counters.missed,
            })
            print(json.dumps(samples[-1]), flush=True)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
        sub.close()
        runtime_out.close()
    (args.out / "soak.json").write_text(json.dumps(samples, indent=1))
    t = np.array([s["t_s"] for s in samples], float)
    series = {k: np.array([np.nan if s[k] is None else s[k] for s in samples], float)
              for k in ("rss_mb", "frame_ms", "publish_queue")}
    summary: dict[str, Any] = {k: trend(t, v) for k, v in series.items()}
    summary["publish_queue"]["max"] = float(np.nanmax(series["publish_queue"]))
    summary["poses_received"] = samples[-1]["poses_received"] if samples else 0
    summary["missed"] = samples[-1]["missed"] if samples else 0
    summary["exit"] = proc.returncode
    summary["runtime_summary"] = [line.strip() for line in
                                  (args.out / "runtime.txt").read_text().splitlines()
                                  if line.strip().startswith(("keyframes", "local mapping",
                                                              "stopped", "replayed"))]
    (args.out / "soak_summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))
    _plot(t, series, args.out / "soak.png")
    return 0


def _plot(t: np.ndarray, series: dict[str, np.ndarray], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7, 6), dpi=90, sharex=True)
    labels = {"rss_mb": "RSS [MiB]", "frame_ms": "frame time [ms]",
              "publish_queue": "publish queue [poses]"}
    for ax, (k, v) in zip(axes, series.items(), strict=True):
        ax.plot(t / 60.0, v, ".-", ms=3, lw=0.8)
        ax.set_ylabel(labels[k])
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("minutes")
    axes[0].set_title("edge-slam --replay --loop soak (issue 11)")
    fig.tight_layout()
    tmp = out.with_name(out.name + ".part")
    fig.savefig(tmp, format="png")
    plt.close(fig)
    tmp.replace(out)


if __name__ == "__main__":
    sys.exit(main())
