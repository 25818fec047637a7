"""``edge-slam listen``: print the poses and status that devices publish, live.

``edge-slam listen [--device ID|all] [--connect ENDPOINT] [--plot FILE] [--count N] [--timeout S]``

Prints one line per pose (``pose cam0 #12 t=1.234567890 ok map=0 p=[...] q=[...]``), one per
status message and one when a device appears or disappears; at the end a summary line and,
with ``--plot``, a top-down picture of each device's trajectory. Stops after ``--count`` poses,
after ``--timeout`` seconds, or on Ctrl-C / SIGTERM (also when a script started it in the
background, with SIGINT ignored; a second signal stops at once). Exit status 0; 1 if ``--count``
was not reached or no zenoh peer or router was ever reached (said in one line). ``--plot`` is
checked (matplotlib installed, the path writable) before the session opens.

The summary counts ``missed`` honestly: per device, every seq up to the highest received that
never arrived, including those before the first one received (a device starts at seq 0).
"""

from __future__ import annotations

import argparse
import contextlib
import queue
import sys
import time
from typing import Any

from edge.cli_util import run_with_error_boundary, setup_logging
from edge.publish.config import DEFAULT_LISTENER_CONNECT, MODES, build_zenoh_config
from edge.publish.messages import MessageError, PoseMessage, StatusMessage
from edge.publish.plot import check_plot_path, write_topdown_plot
from edge.publish.subscribe import Subscription
from edge.sources.shutdown import handle_shutdown_signals


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="edge-slam listen",
        description="Print the pose stream and status that edge-slam devices publish over Zenoh.")
    p.add_argument("--device", default="all", metavar="ID|all",
                   help="one device id, or all (default)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="router or device to connect to (repeatable; default "
                        "tcp/127.0.0.1:7447)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="also listen on ENDPOINT (devices may connect here)")
    p.add_argument("--mode", choices=MODES[:2], default=None,
                   help="zenoh mode (default peer; client talks through one router only)")
    p.add_argument("--zenoh-config", default=None, metavar="FILE", help="a zenoh json5 config")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="write a top-down trajectory picture (PNG) at the end")
    p.add_argument("--count", type=int, default=None, metavar="N", help="stop after N poses")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="stop after S seconds")
    p.add_argument("--no-status", action="store_true", help="do not print status messages")
    p.add_argument("-q", "--quiet", action="store_true", help="print only the summary")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    return p


def format_pose(m: PoseMessage) -> str:
    head = f"pose {m.device} #{m.seq} t={m.t_ns / 1e9:.9f} {m.state} map={m.map_id}"
    if m.p is None or m.q is None:
        return head + " (no pose)"
    p = " ".join(f"{v:+.3f}" for v in m.p)
    q = " ".join(f"{v:+.4f}" for v in m.q)
    return f"{head} p=[{p}] q=[{q}]"


def format_status(m: StatusMessage) -> str:
    return (f"status {m.device} {m.state} {m.fps:.1f} fps, dropped {m.dropped_frames} frames, "
            f"{m.publish_dropped} msgs, model {m.model_id or '-'}, up {m.uptime_s:.0f} s")


def format_summary(n_poses: int, sub: Subscription) -> str:
    """The last line: what arrived and what did not."""
    c = sub.counters
    line = (f"received {n_poses} poses from {len(c.last_seq)} device(s); missed {c.missed} "
            f"({c.missed_before_first} before the first received, the rest in seq gaps), "
            f"{c.bad} undecodable, {c.restarts} restarts")
    if c.duplicates:
        line += f", {c.duplicates} duplicates dropped"
    return line


def _listen(args: argparse.Namespace) -> int:
    if args.plot:
        check_plot_path(args.plot)
    conf = build_zenoh_config(connect=args.connect, listen=args.listen,
                              config_file=args.zenoh_config, mode=args.mode, role="listener")
    events: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=100_000)

    def put(kind: str, value: Any) -> None:
        with contextlib.suppress(queue.Full):
            events.put_nowait((kind, value))

    tracks: dict[str, list[tuple[float, float, float]]] = {}
    n_poses = 0
    deadline = None if args.timeout is None else time.monotonic() + args.timeout
    sub = Subscription(lambda m: put("pose", m), device=args.device, conf=conf,
                       on_status=None if args.no_status else (lambda m: put("status", m)),
                       on_presence=lambda d, alive: put("presence", (d, alive)),
                       on_error=lambda e: put("error", e))
    def handle(kind: str, value: Any) -> None:
        nonlocal n_poses
        if kind == "pose":
            n_poses += 1
            if value.p is not None:
                tracks.setdefault(value.device, []).append(value.p)
            line = format_pose(value)
        elif kind == "status":
            line = format_status(value)
        elif kind == "presence":
            line = f"device {value[0]} {'appeared' if value[1] else 'disappeared'}"
        else:
            assert isinstance(value, MessageError)
            line = f"bad message: {value}"
        if not args.quiet:
            print(line, flush=True)

    try:
        # SIGINT / SIGTERM: leave the loop and print the summary (a second one: now)
        with handle_shutdown_signals(doing="printing the summary") as stop:
            while (args.count is None or n_poses < args.count) and not stop.requested:
                sub.peers_reached()
                wait = 0.2 if deadline is None else min(0.2, deadline - time.monotonic())
                if wait <= 0:
                    break
                try:
                    kind, value = events.get(timeout=wait)
                except queue.Empty:
                    continue
                handle(kind, value)
    finally:
        sub.close()
        # what arrived before the stop (Ctrl-C, --timeout) but was not handled yet is handled
        # now, so the count printed is what the subscription received
        while args.count is None or n_poses < args.count:
            try:
                handle(*events.get_nowait())
            except queue.Empty:
                break
        print(format_summary(n_poses, sub), flush=True)
        reached = sub.peers_reached()
        if not reached:
            where = ", ".join(args.connect + args.listen) or DEFAULT_LISTENER_CONNECT
            print(f"edge-slam listen: no zenoh peer or router was reached ({where}): is the "
                  f"device or router running there?", file=sys.stderr, flush=True)
        if args.plot:
            out = write_topdown_plot(tracks, args.plot)
            print(f"wrote {out}", flush=True)
    if not reached:
        return 1
    return 1 if args.count is not None and n_poses < args.count else 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_with_error_boundary(lambda: _listen(args), "edge-slam listen")


if __name__ == "__main__":
    sys.exit(main())
