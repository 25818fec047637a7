"""First contact over Zenoh (issue 11): nothing lost at the start, misses counted honestly,
"nobody reached" said, a taken port explained. Loopback only."""

from __future__ import annotations

import argparse
import json
import logging
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from edge.publish.cli_args import publisher_from_args
from edge.publish.config import ZenohSessionError, build_zenoh_config, open_session
from edge.publish.listen_cmd import format_summary
from edge.publish.subscribe import Subscription, SubscriptionCounters, subscribe_poses
from edge.publish.zenoh_pub import ZenohPublisher
from tests.edge.publish.helpers import REPO, finish, free_port, spawn, stop, wait_ready


def _wait_until(cond: object, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if callable(cond) and cond():
            return True
        time.sleep(0.02)
    return False


# --- counting (no network) -------------------------------------------------------------------

def test_missed_counts_the_seqs_before_the_first_received() -> None:
    c = SubscriptionCounters()
    for seq in (68, 69, 70):  # joined late: seqs 0..67 never arrived
        assert c.count("cam0", seq)
    assert c.missed == 68 and c.missed_before_first == 68 and c.poses == 3


def test_gaps_duplicates_late_arrivals_and_restarts() -> None:
    c = SubscriptionCounters()
    for seq in (0, 1, 2, 5, 6):  # 3 and 4 missing
        c.count("a", seq)
    assert c.missed == 2
    assert not c.count("a", 5)  # the same pose twice: dropped, not counted
    assert c.duplicates == 1 and c.missed == 2
    assert c.count("a", 3)  # arrived late: fills its gap
    assert c.missed == 1
    for seq in (0, 1):  # the device restarted (seq far back): a new run
        c.count("b", seq)
    for seq in range(100, 103):
        c.count("a", seq)
    c.count("a", 0)
    assert c.restarts == 1
    # run 1 of "a": 0..102 with 0,1,2,3,5,6,100,101,102 received -> 94 missed; run 2: none yet
    assert c.missed == 94
    assert c.poses == 5 + 1 + 2 + 3 + 1


def test_listen_summary_states_missed_before_first() -> None:
    class _Sub:
        counters = SubscriptionCounters()

    for seq in (10, 11, 13):
        _Sub.counters.count("cam0", seq)
    line = format_summary(3, _Sub())  # type: ignore[arg-type]
    assert line.startswith("received 3 poses from 1 device(s); missed 11 (10 before the first "
                           "received, the rest in seq gaps)")


# --- processes on loopback -------------------------------------------------------------------

@pytest.mark.slow
def test_listener_started_first_gets_every_pose_from_seq_0(tmp_path: Path) -> None:
    """The issue's case: the listener runs first and retries its connection; the device starts
    publishing at once. The first poses go out before the two are linked; the publisher's
    cache and the subscriber's history bring them back."""
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    got: list[int] = []
    sub = subscribe_poses(lambda m: got.append(m.seq), connect=[ep])
    pub = None
    try:
        time.sleep(0.6)  # the listener is now in its retry back-off
        pub = spawn("publisher", str(tmp_path / "pub.json"), "cam0", "120", "100",
                    "--listen", ep, "--warmup", "0", "--hold", "4.0")
        wait_ready(pub)
        assert _wait_until(lambda: len(got) >= 120, 12.0), (len(got), got[:5])
        finish(pub)
    finally:
        if pub is not None:
            stop(pub)
        sub.close()
    assert got == list(range(120))
    assert sub.counters.missed == 0 and sub.counters.duplicates == 0
    summary = json.loads((tmp_path / "pub.json").read_text())
    assert summary["counters"]["poses_sent"] == 120


@pytest.mark.slow
def test_listener_that_joins_late_counts_what_it_never_got(tmp_path: Path) -> None:
    """A subscriber without history joins a running stream: what came before is missed."""
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    pub = spawn("publisher", str(tmp_path / "pub.json"), "cam0", "150", "50",
                "--listen", ep, "--warmup", "0", "--hold", "1.0")
    got: list[int] = []
    sub = None
    try:
        wait_ready(pub)
        time.sleep(1.0)  # about 50 poses already published
        sub = subscribe_poses(lambda m: got.append(m.seq), connect=[ep], history=False)
        finish(pub, timeout_s=20)
        time.sleep(0.3)
    finally:
        stop(pub)
        if sub is not None:
            sub.close()
    assert got and got[0] > 10, got[:3]
    assert got == list(range(got[0], 150))
    assert sub.counters.missed == got[0] == sub.counters.missed_before_first


def test_publisher_that_reaches_nobody_says_so(caplog: pytest.LogCaptureFixture) -> None:
    dead = f"tcp/127.0.0.1:{free_port()}"  # nothing listens there
    conf = build_zenoh_config(connect=[dead], listen=[f"tcp/127.0.0.1:{free_port()}"])
    caplog.set_level(logging.INFO, logger="edge.publish.zenoh_pub")
    pub = ZenohPublisher.open(conf, "cam0")
    for i in range(5):
        pub.pose(1000 + i, "ok", 0, np.eye(4))
    time.sleep(0.3)
    pub.close()
    line = pub.delivery_line()
    assert line.startswith("publisher cam0: 5 poses published but no zenoh peer or router was "
                           f"reached (connect {dead}): nobody received them")
    warned = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert any(r.getMessage() == line for r in warned)


def test_publisher_reports_poses_sent_while_a_subscriber_matched() -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    pub = ZenohPublisher.open(build_zenoh_config(listen=[ep]), "cam1")
    got: list[int] = []
    sub = subscribe_poses(lambda m: got.append(m.seq), connect=[ep])
    try:
        assert _wait_until(lambda: pub._matched, 5.0)
        for i in range(20):
            pub.pose(1000 + i, "ok", 0, np.eye(4))
        assert _wait_until(lambda: len(got) == 20, 5.0), got
    finally:
        pub.close()
        sub.close()
    assert pub.counters.poses_matched == 20
    assert "20 poses published, 20 of them while a subscriber was matched" in pub.delivery_line()


def test_a_taken_port_says_what_to_do_instead() -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    holder = open_session(build_zenoh_config(listen=[ep]), "holder")
    try:
        args = argparse.Namespace(no_publish=False, device_id="cam0", zenoh_connect=[],
                                  zenoh_listen=[ep], zenoh_config=None, zenoh_mode=None,
                                  ros2=False, ros2_domain=None, ros2_topic=None)
        with pytest.raises(ZenohSessionError) as info:
            publisher_from_args(args)
        msg = str(info.value)
        assert "Address already in use" in msg
        assert "--no-publish" in msg and "--zenoh-listen" in msg and "--zenoh-connect" in msg
        assert "\n" not in msg
        with pytest.raises(ZenohSessionError, match="pass --listen with another port"):
            Subscription(lambda m: None, conf=build_zenoh_config(listen=[ep], role="listener"))
    finally:
        holder.close()


@pytest.mark.slow
def test_listen_to_nobody_exits_1_and_says_so(tmp_path: Path) -> None:
    dead = f"tcp/127.0.0.1:{free_port()}"
    cli = subprocess.run([sys.executable, "-m", "edge.cli", "listen", "--connect", dead,
                          "--timeout", "1.5"], check=False, cwd=REPO, capture_output=True,
                         text=True, timeout=30)
    assert cli.returncode == 1
    assert f"no zenoh peer or router was reached ({dead})" in cli.stderr
    assert "Traceback" not in cli.stderr
    assert cli.stdout.startswith("received 0 poses")



@pytest.mark.slow
def test_listen_cli_started_first_and_stopped_at_once_counts_everything(tmp_path: Path) -> None:
    """The issue's commands: ``edge-slam listen`` first, then a device; Ctrl-C right after the
    device is done. Everything the subscription received is counted (nothing left unread)."""
    import signal

    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    cli = subprocess.Popen([sys.executable, "-m", "edge.cli", "listen", "-q", "--connect", ep,
                            "--timeout", "60"], cwd=REPO, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    pub = None
    try:
        time.sleep(1.0)
        pub = spawn("publisher", str(tmp_path / "pub.json"), "cam0", "120", "40",
                    "--listen", ep, "--warmup", "0", "--hold", "1.5")
        wait_ready(pub)
        finish(pub, timeout_s=30)
        cli.send_signal(signal.SIGINT)
        out, err = cli.communicate(timeout=30)
    finally:
        if pub is not None:
            stop(pub)
        if cli.poll() is None:
            cli.kill()
            cli.communicate()
    assert "Traceback" not in err
    assert out.splitlines()[-1].startswith(
        "received 120 poses from 1 device(s); missed 0 (0 before the first received"), out


def _catches(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has a handler installed for ``sig`` (Linux: /proc SigCgt)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (sig - 1) & 1)
    return False


@pytest.mark.parametrize("sig_name", ["SIGINT", "SIGTERM"])
def test_listen_started_in_the_background_stops_on_a_signal_with_its_summary(
        sig_name: str) -> None:
    """A script's ``edge-slam listen ... &`` inherits SIGINT ignored; ``kill -INT`` or ``kill``
    (SIGTERM) must still end it with its summary line, not leave it running or kill it mute."""
    import signal

    sig = getattr(signal, sig_name)
    import shlex

    listen = shlex.join([sys.executable, "-m", "edge.cli", "listen", "-q", "--connect",
                         f"tcp/127.0.0.1:{free_port()}", "--timeout", "120"])
    # what a shell does to a job it starts in the background: SIGINT ignored, kept over exec
    cli = subprocess.Popen(["sh", "-c", f"trap '' INT; exec {listen}"], cwd=REPO,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.monotonic()
        while not (_catches(cli.pid, signal.SIGINT) and _catches(cli.pid, signal.SIGTERM)):
            assert cli.poll() is None and time.monotonic() - t0 < 60, "listen never got going"
            time.sleep(0.05)
        cli.send_signal(sig)
        out, err = cli.communicate(timeout=30)
    finally:
        if cli.poll() is None:
            cli.kill()
            cli.communicate()
    assert "Traceback" not in err
    assert out.splitlines()[-1].startswith("received 0 poses from 0 device(s)"), out
    assert cli.returncode == 1  # nothing was reached, said in one line
    assert "no zenoh peer or router was reached" in err


def test_gap_fill_fetches_what_zenoh_history_did_not_bring() -> None:
    """When the first pose a subscriber sees from a device is not seq 0 (zenoh's history came
    too late or held less), it asks the device for the earlier ones and delivers all in order."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    session = open_session(build_zenoh_config(listen=[ep]), "test")
    pub = ZenohPublisher(session, "cam2", owns_session=False, zenoh_cache=1)
    got: list[int] = []
    sub = None
    try:
        for i in range(30):
            pub.pose(1000 + i, "ok", 0, np.eye(4))
        time.sleep(0.5)  # all sent; zenoh's cache now holds only seq 29
        sub = subscribe_poses(lambda m: got.append(m.seq), connect=[ep])
        assert _wait_until(lambda: len(got) >= 30, 8.0), got
    finally:
        if sub is not None:
            sub.close()
        pub.close()
        session.close()
    assert got == list(range(30))
    assert sub.counters.missed == 0 and sub.counters.missed_before_first == 0
