"""Network faults (issue 11): a subscriber that stalls, a peer that vanishes. The publisher's
calls stay fast (tracking speed unchanged) and the counters match what arrived. The router that
dies and comes back is in test_pubsub_processes.py."""

from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from edge.publish.subscribe import subscribe_poses
from tests.edge.publish.helpers import finish, free_port, read_jsonl, spawn, stop, wait_ready


@pytest.mark.slow
def test_a_stalled_subscriber_costs_the_publisher_nothing(tmp_path: Path) -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    n = 400
    pub = spawn("publisher", str(tmp_path / "pub.json"), "cam0", str(n), "200",
                "--listen", ep, "--warmup", "2.0", "--hold", "3.0")
    got: list[int] = []
    stall = threading.Event()

    def on_pose(m: object) -> None:
        got.append(m.seq)  # type: ignore[attr-defined]
        if len(got) == 50:
            stall.set()
            time.sleep(1.0)  # the application's callback hangs for a second

    sub = None
    try:
        wait_ready(pub)
        sub = subscribe_poses(on_pose, connect=[ep])
        finish(pub, timeout_s=30)
    finally:
        stop(pub)
        if sub is not None:
            time.sleep(0.5)
            sub.close()
    assert stall.is_set()
    summary = json.loads((tmp_path / "pub.json").read_text())
    calls = np.array(summary["calls_s"])
    # the stall blocks only the subscriber's own thread. A publisher blocked by it would block
    # most calls once its queue fills (the median shows it) and the calls meanwhile for the
    # stall's second (the max shows it). Tighter bounds measure the machine's load: p99 < 50 ms
    # and max < 50 ms both failed on a busy 2-core machine (a call descheduled for 100 ms).
    assert np.median(calls) < 5e-3, np.median(calls)
    assert calls.max() < 0.5, calls.max()
    assert summary["counters"]["poses_sent"] == n
    c = sub.counters
    # whatever zenoh dropped while the callback hung is counted, not hidden
    assert c.poses == len(got) == len(set(got))
    assert c.poses + c.missed == max(got) + 1
    assert max(got) == n - 1


@pytest.mark.slow
def test_publisher_whose_subscriber_vanishes_goes_on(tmp_path: Path) -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    n = 600
    pub = spawn("publisher", str(tmp_path / "pub.json"), "cam0", str(n), "200",
                "--listen", ep, "--warmup", "2.0", "--hold", "0.5")
    sub = None
    try:
        wait_ready(pub)
        sub = spawn("subscriber", str(tmp_path / "sub.jsonl"), "30", "--connect", ep)
        wait_ready(sub)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            if (tmp_path / "sub.jsonl").exists() and len(read_jsonl(tmp_path / "sub.jsonl")) > 50:
                break
            time.sleep(0.05)
        sub.send_signal(signal.SIGKILL)  # the peer vanishes without a goodbye
        sub.wait(5)
        finish(pub, timeout_s=30)
    finally:
        stop(pub)
        if sub is not None:
            stop(sub)
    got = [m["seq"] for m in read_jsonl(tmp_path / "sub.jsonl")]
    assert 50 < len(got) < n
    assert got == list(range(len(got)))
    summary = json.loads((tmp_path / "pub.json").read_text())
    calls = np.array(summary["calls_s"])
    # a publisher blocked by the dead link would block most calls once its queue fills (the
    # median shows it) and a call until zenoh declares the link dead, seconds later (the max
    # shows it); max < 50 ms measured the machine's load (a call descheduled for 100 ms)
    assert np.median(calls) < 5e-3, np.median(calls)
    assert calls.max() < 0.5, calls.max()
    assert summary["counters"]["poses_sent"] == n
    assert summary["counters"]["send_errors"] == 0
