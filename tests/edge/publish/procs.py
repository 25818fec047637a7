"""Child processes for the publish tests: ``python -m tests.edge.publish.procs KIND ...``.

* ``router PORT [CONFIG]``: a zenoh router on tcp/127.0.0.1:PORT (or as CONFIG says) until killed.
* ``publisher OUT DEVICE N HZ [--connect E] [--listen E] [--config F] [--hold S] [--ros2]``:
  publishes poses ``known_pose(i)`` for i < N at HZ, then holds the session S seconds; writes a
  JSON summary (per-call times of ``pose()``) to OUT.
* ``subscriber OUT SECONDS [--connect E] [--mode M] [--device D] [--stop-after N]``: records
  every pose received (decoded) as JSON lines in OUT.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

import numpy as np

from edge.transforms import make_T, so3_exp


def known_pose(i: int) -> np.ndarray:
    """A deterministic, non-trivial pose for frame i (rotation about a tilted axis, helix)."""
    R = so3_exp(np.array([0.01 * i, 0.3, -0.2 + 0.001 * i]))
    t = np.array([np.cos(0.05 * i), 0.01 * i, np.sin(0.05 * i)])
    return make_T(R, t)


def known_t_ns(i: int) -> int:
    return 1_700_000_000_123_456_789 + i * 33_333_333


def _router(args: argparse.Namespace) -> int:
    import zenoh

    if args.config:
        conf = zenoh.Config.from_file(args.config)
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", '"router"')
        conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{args.port}"]))
        conf.insert_json5("scouting/multicast/enabled", "false")
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGINT})
    session = zenoh.open(conf)
    print("router ready", flush=True)
    signal.sigwait({signal.SIGTERM, signal.SIGINT})
    session.close()
    return 0


def _publisher(args: argparse.Namespace) -> int:
    from edge.publish.config import build_zenoh_config
    from edge.publish.zenoh_pub import ZenohPublisher

    conf = build_zenoh_config(connect=args.connect, listen=args.listen, config_file=args.config)
    pub = ZenohPublisher.open(conf, args.device, ros2_domain=0 if args.ros2 else None)
    print("publisher ready", flush=True)
    time.sleep(args.warmup)
    period = 1.0 / args.hz
    calls: list[float] = []
    t_next = time.perf_counter()
    for i in range(args.n):
        T = known_pose(i)
        t0 = time.perf_counter()
        pub.pose(known_t_ns(i), "ok", 0, T)
        pub.status(args.hz, 0, "ok", "test-model")
        calls.append(time.perf_counter() - t0)
        t_next += period
        time.sleep(max(0.0, t_next - time.perf_counter()))
    time.sleep(args.hold)
    pub.close()
    Path(args.out).write_text(json.dumps({"calls_s": calls, "counters": vars(pub.counters)}))
    return 0


def _subscriber(args: argparse.Namespace) -> int:
    from edge.publish.subscribe import subscribe_poses

    out = open(args.out, "w")  # noqa: SIM115
    got = [0]

    def on_pose(m: object) -> None:
        out.write(json.dumps({**vars(m), "recv_ns": time.time_ns()}) + "\n")
        out.flush()
        got[0] += 1

    with subscribe_poses(on_pose, device=args.device, connect=args.connect, mode=args.mode):
        print("subscriber ready", flush=True)
        t_end = time.monotonic() + args.seconds
        while time.monotonic() < t_end and (args.stop_after is None or got[0] < args.stop_after):
            time.sleep(0.01)
    out.close()
    return 0


def main() -> int:
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="kind", required=True)
    r = sub.add_parser("router")
    r.add_argument("port", type=int)
    r.add_argument("--config", default=None)
    q = sub.add_parser("publisher")
    q.add_argument("out")
    q.add_argument("device")
    q.add_argument("n", type=int)
    q.add_argument("hz", type=float)
    q.add_argument("--connect", action="append", default=[])
    q.add_argument("--listen", action="append", default=[])
    q.add_argument("--config", default=None)
    q.add_argument("--warmup", type=float, default=0.5)
    q.add_argument("--hold", type=float, default=0.5)
    q.add_argument("--ros2", action="store_true")
    s = sub.add_parser("subscriber")
    s.add_argument("out")
    s.add_argument("seconds", type=float)
    s.add_argument("--connect", action="append", default=[])
    s.add_argument("--mode", default=None)
    s.add_argument("--device", default="all")
    s.add_argument("--stop-after", type=int, default=None)
    args = p.parse_args()
    return {"router": _router, "publisher": _publisher, "subscriber": _subscriber}[args.kind](args)


if __name__ == "__main__":
    sys.exit(main())
