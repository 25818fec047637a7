"""Real processes on loopback: a publisher, a subscriber, a router killed and restarted."""

from __future__ import annotations

import dataclasses
import itertools
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from edge.publish.messages import PoseMessage, pose_from_T
from edge.publish.subscribe import Subscription, latest_pose, subscribe_poses
from tests.edge.publish.helpers import (
    REPO,
    finish,
    free_port,
    read_jsonl,
    spawn,
    stop,
    wait_ready,
)
from tests.edge.publish.procs import known_pose, known_t_ns


def expected(i: int, device: str = "cam0") -> PoseMessage:
    return pose_from_T(device, i, known_t_ns(i), state="ok", map_id=0,
                       T_world_cam=known_pose(i))


def wait_until(cond: object, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if callable(cond) and cond():
            return True
        time.sleep(0.02)
    return False


@pytest.mark.slow
def test_publisher_to_subscriber_process_counts_order_content(tmp_path: Path) -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    pub = spawn("publisher", str(tmp_path / "pub.json"), "cam0", "300", "300",
                "--listen", ep, "--warmup", "2.0")
    sub = None
    try:
        wait_ready(pub)
        sub = spawn("subscriber", str(tmp_path / "sub.jsonl"), "15", "--connect", ep,
                    "--stop-after", "300")
        wait_ready(sub)
        finish(pub)
        finish(sub)
    finally:
        stop(pub)
        if sub is not None:
            stop(sub)
    got = read_jsonl(tmp_path / "sub.jsonl")
    assert len(got) == 300
    assert [m["seq"] for m in got] == list(range(300))
    for m in got:
        want = expected(m["seq"])
        assert m["t_ns"] == want.t_ns
        assert tuple(m["p"]) == want.p  # JSON floats round-trip exactly
        assert tuple(m["q"]) == want.q
        assert m["device"] == "cam0" and m["state"] == "ok"
    summary = json.loads((tmp_path / "pub.json").read_text())
    assert summary["counters"]["poses_sent"] == 300
    assert summary["counters"]["poses_dropped"] == 0


@pytest.mark.slow
def test_late_joiner_gets_latest_pose_at_once_and_liveliness(tmp_path: Path) -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    presence: list[tuple[str, bool]] = []
    pub = spawn("publisher", str(tmp_path / "pub.json"), "cam7", "5", "100",
                "--listen", ep, "--warmup", "0.3", "--hold", "3.0")
    wait_ready(pub)
    watcher = subscribe_poses(lambda m: None, connect=[ep], history=False,
                              on_presence=lambda d, alive: presence.append((d, alive)))
    try:
        assert wait_until(lambda: ("cam7", True) in presence, 5.0), presence
        seen: list[PoseMessage] = []

        def latest_is_4() -> bool:
            m = latest_pose("cam7", connect=[ep], timeout_s=1.0)
            if m is not None and m.seq == 4:
                seen.append(m)
                return True
            return False

        assert wait_until(latest_is_4, 5.0)
        assert dataclasses.replace(seen[0], wall_ns=0) == expected(4, "cam7")
        # A subscriber that joins now gets the publisher's cache first: every pose from seq 0.
        first: list[PoseMessage] = []
        t0 = time.monotonic()
        with subscribe_poses(first.append, device="cam7", connect=[ep]) as late:
            assert wait_until(lambda: len(first) == 5, 3.0)
        assert time.monotonic() - t0 < 4.0
        assert [m.seq for m in first] == [0, 1, 2, 3, 4]
        assert late.counters.missed == 0
        finish(pub)
        assert wait_until(lambda: ("cam7", False) in presence, 5.0), presence
        assert presence.index(("cam7", True)) < presence.index(("cam7", False))
    finally:
        stop(pub)
        watcher.close()


@pytest.mark.slow
def test_liveliness_disappears_when_publisher_is_killed(tmp_path: Path) -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    presence: list[tuple[str, bool]] = []
    watcher = subscribe_poses(lambda m: None, listen=[ep], history=False,
                              on_presence=lambda d, alive: presence.append((d, alive)))
    pub = spawn("publisher", str(tmp_path / "pub.json"), "cam9", "0", "100",
                "--connect", ep, "--hold", "30")
    try:
        wait_ready(pub)
        assert wait_until(lambda: ("cam9", True) in presence, 5.0), presence
        pub.send_signal(signal.SIGKILL)
        pub.wait(5)
        assert wait_until(lambda: ("cam9", False) in presence, 5.0), presence
    finally:
        stop(pub)
        watcher.close()


@pytest.mark.slow
def test_router_killed_and_restarted_mid_stream(tmp_path: Path) -> None:
    """Publisher (peer) and subscriber (client, so only the router links them) survive a router
    that dies and comes back: the publisher's calls stay fast, the subscriber receives again
    and recovers what was published meanwhile from the publisher's cache."""
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    router = spawn("router", str(port))
    pub = sub = None
    try:
        wait_ready(router)
        n, hz = 1600, 200.0
        pub = spawn("publisher", str(tmp_path / "pub.json"), "cam0", str(n), str(hz),
                    "--connect", ep, "--warmup", "1.5")
        wait_ready(pub)
        received: list[tuple[float, int]] = []
        sub = subscribe_poses(lambda m: received.append((time.monotonic(), m.seq)),
                              connect=[ep], mode="client")
        assert wait_until(lambda: len(received) > 100, 8.0), len(received)
        router.send_signal(signal.SIGKILL)
        router.wait(5)
        t_kill = time.monotonic()
        time.sleep(1.5)
        before = [s for t, s in received if t < t_kill + 0.2]
        router = spawn("router", str(port))
        wait_ready(router)
        t_back = time.monotonic()
        finish(pub, timeout_s=20)
        after = [s for t, s in received if t > t_back]
        assert after, "nothing received after the router came back"
        assert min(after) > max(before)
        assert all(b > a for a, b in itertools.pairwise(after)), "out of order"
        assert after[-1] == n - 1
        # The poses published while the router was down (1.5 s at 200 Hz, within the
        # publisher's cache) are recovered when it comes back: nothing lost, nothing counted.
        assert [s for _, s in received] == list(range(n))
        assert sub.counters.missed == 0
        summary = json.loads((tmp_path / "pub.json").read_text())
        calls = np.array(summary["calls_s"])
        # never blocked by the dead router: the typical call stays far below a frame period and
        # none waits for the network, which would take the router's 1.5 s absence (p99 or max
        # bounds of 50 ms measured the machine's load: a call descheduled for 100 ms)
        assert np.median(calls) < 1e-3, np.median(calls)
        assert calls.max() < 0.5, calls.max()
        assert summary["counters"]["poses_sent"] == n
    finally:
        for proc in (pub, router):
            if proc is not None:
                stop(proc)
        if sub is not None:
            sub.close()


@pytest.mark.slow
def test_listen_cli_prints_stream_and_writes_plot(tmp_path: Path) -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    pub = spawn("publisher", str(tmp_path / "pub.json"), "cam0", "60", "100",
                "--listen", ep, "--warmup", "6.0", "--hold", "1.0")  # a slow start-up under load
    try:
        wait_ready(pub)
        plot = tmp_path / "track.png"
        cli = subprocess.run(
            [sys.executable, "-m", "edge.cli", "listen", "--connect", ep, "--count", "60",
             "--timeout", "25", "--plot", str(plot)],
            check=False, cwd=REPO, capture_output=True, text=True, timeout=30)
        finish(pub)
    finally:
        stop(pub)
    assert cli.returncode == 0, cli.stderr
    lines = cli.stdout.splitlines()
    poses = [ln for ln in lines if ln.startswith("pose cam0 #")]
    assert [int(ln.split()[2][1:]) for ln in poses] == list(range(60))
    assert any(ln.startswith("status cam0 ok") for ln in lines)
    assert "device cam0 appeared" in lines
    assert any(ln.startswith("received 60 poses from 1 device(s); missed 0") for ln in lines)
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_messages_reach_on_error_with_one_line(tmp_path: Path) -> None:
    import zenoh

    from edge.publish.config import build_zenoh_config, open_session

    port = free_port()
    session = open_session(build_zenoh_config(listen=[f"tcp/127.0.0.1:{port}"]), "test")
    errors: list[str] = []
    good: list[PoseMessage] = []
    sub = Subscription(good.append, session=session, history=False,
                       on_error=lambda e: errors.append(str(e)))
    try:
        session.put("edge/bad/pose", b"{not json", encoding=zenoh.Encoding.APPLICATION_JSON)
        session.put("edge/bad/pose", json.dumps({"schema": "edge.pose/2"}).encode())
        assert wait_until(lambda: len(errors) == 2, 3.0), errors
    finally:
        sub.close()
        session.close()
    assert good == []
    assert errors[0].startswith("edge/bad/pose: not valid JSON")
    assert errors[1] == ("edge/bad/pose: schema 'edge.pose/2' is not supported "
                         "(this build reads edge.pose/1)")
    assert sub.counters.bad == 2
    assert all("\n" not in e for e in errors)
