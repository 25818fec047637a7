"""Zenoh publishing benchmark: end-to-end pose latency and sustained 1 kHz publishing.

    python -m bench.zenoh_latency [--seconds-30hz 20] [--seconds-1khz 60] [--out FILE.json]

Runs the publisher (``ZenohPublisher``) in this process and a subscriber in a second process on
loopback (``tcp/127.0.0.1:<free port>``, multicast scouting off). Latency is measured from the
moment the runtime calls ``pose()`` (the publisher stamps ``wall_ns`` there) to the subscriber's
callback in the other process (both read the same machine's wall clock). Phases:

1. 30 Hz: latency p50 / p99 / max.
2. 1 kHz for ``--seconds-1khz``: messages sent vs received (seq gaps), latency, and the cost of
   one ``pose()`` call on the caller's thread (p50 / p99 / max), plus this process's CPU use.
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from edge.publish.config import build_zenoh_config, close_session, open_session
from edge.publish.zenoh_pub import ZenohPublisher
from edge.transforms import make_T, so3_exp


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _subscriber(endpoint: str, out: Path, timeout_s: float) -> int:
    from edge.publish.subscribe import subscribe_poses

    records: dict[str, list[tuple[int, int]]] = {}
    done = [False]

    def on_pose(m: Any) -> None:
        if m.state == "lost":
            done[0] = True
            return
        records.setdefault(m.device, []).append((m.seq, time.time_ns() - m.wall_ns))

    with subscribe_poses(on_pose, connect=[endpoint], history=False):
        print("subscriber ready", flush=True)
        t_end = time.monotonic() + timeout_s
        while not done[0] and time.monotonic() < t_end:
            time.sleep(0.05)
    out.write_text(json.dumps(records))
    return 0


def _run_phase(pub: ZenohPublisher, hz: float, seconds: float) -> dict[str, Any]:
    n = int(hz * seconds)
    period = 1.0 / hz
    calls = np.empty(n)
    T = make_T(so3_exp(np.array([0.1, 0.2, 0.3])), np.array([1.0, 2.0, 3.0]))
    cpu0, wall0 = time.process_time(), time.perf_counter()
    t_next = time.perf_counter()
    for i in range(n):
        T[0, 3] = 0.001 * i
        t0 = time.perf_counter()
        pub.pose(1_000_000 * i, "ok", 0, T)
        calls[i] = time.perf_counter() - t0
        pub.status(hz, 0, "ok", "bench")
        t_next += period
        delay = t_next - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    wall = time.perf_counter() - wall0
    return {"n": n, "hz": hz, "achieved_hz": n / wall,
            "cpu_percent": 100 * (time.process_time() - cpu0) / wall,
            "call_us": {"p50": float(np.percentile(calls, 50) * 1e6),
                        "p99": float(np.percentile(calls, 99) * 1e6),
                        "max": float(calls.max() * 1e6), "mean": float(calls.mean() * 1e6)}}


def _latency(records: list[tuple[int, int]], n: int) -> dict[str, Any]:
    seqs = [s for s, _ in records]
    lat = np.array([ns for _, ns in records]) / 1e6
    return {"received": len(records), "sent": n, "lost": n - len(set(seqs)),
            "in_order": seqs == sorted(seqs),
            "latency_ms": {"p50": float(np.percentile(lat, 50)),
                           "p99": float(np.percentile(lat, 99)),
                           "max": float(lat.max())} if len(lat) else None}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.zenoh_latency", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds-30hz", type=float, default=20.0)
    p.add_argument("--seconds-1khz", type=float, default=60.0)
    p.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    p.add_argument("--role", default="main", help=argparse.SUPPRESS)
    p.add_argument("--endpoint", default="", help=argparse.SUPPRESS)
    p.add_argument("--records", type=Path, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.role == "subscriber":
        return _subscriber(args.endpoint, args.records,
                           args.seconds_30hz + args.seconds_1khz + 60)

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    records_path = Path(f"/tmp/zenoh_latency_{time.time_ns()}.json")
    session = open_session(build_zenoh_config(listen=[endpoint]), "bench")
    child = subprocess.Popen(
        [sys.executable, "-m", "bench.zenoh_latency", "--role", "subscriber", "--endpoint",
         endpoint, "--records", str(records_path), "--seconds-30hz", str(args.seconds_30hz),
         "--seconds-1khz", str(args.seconds_1khz)], stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None
    child.stdout.readline()
    time.sleep(1.0)
    results: dict[str, Any] = {}
    try:
        for device, hz, seconds in (("lat30", 30.0, args.seconds_30hz),
                                    ("rate1k", 1000.0, args.seconds_1khz)):
            pub = ZenohPublisher(session, device, owns_session=False)
            time.sleep(0.5)
            results[device] = _run_phase(pub, hz, seconds)
            results[device]["publisher_dropped"] = pub.counters.poses_dropped
            if device == "rate1k":
                time.sleep(0.5)
                pub.pose(0, "lost", 0, None)  # sentinel: the subscriber stops
                time.sleep(0.5)
            pub.close()
        child.wait(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
        close_session(session, "bench")
    records = json.loads(records_path.read_text())
    records_path.unlink()
    for device, r in results.items():
        r.update(_latency([tuple(x) for x in records.get(device, [])], r["n"]))
    for device, r in results.items():
        lat = r["latency_ms"] or {}
        print(f"{device}: {r['hz']:.0f} Hz x {r['n']} (achieved {r['achieved_hz']:.1f} Hz): "
              f"received {r['received']}, lost {r['lost']}, in order {r['in_order']}; "
              f"latency p50 {lat.get('p50', float('nan')):.3f} ms p99 "
              f"{lat.get('p99', float('nan')):.3f} ms max {lat.get('max', float('nan')):.3f} ms;"
              f" pose() call p50 {r['call_us']['p50']:.1f} us p99 {r['call_us']['p99']:.1f} us"
              f" max {r['call_us']['max']:.0f} us; process CPU {r['cpu_percent']:.0f}%")
    if args.out:
        args.out.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
