"""Load (issue 11): another process keeps a core busy while a replay publishes. The replay
slows down instead of dropping frames, every pose arrives, the publisher's queue stays short
and the delivery latency stays bounded."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from edge.publish.messages import PoseMessage, StatusMessage
from edge.publish.subscribe import subscribe_poses
from tests.edge.publish.helpers import REPO, free_port
from tests.edge.slam.recording_fixture import render

_HOG = "import time\nt = time.monotonic()\nwhile time.monotonic() - t < 120:\n    pass\n"


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return render(tmp_path_factory.mktemp("rec") / "easy_dragon", frames=12)


@pytest.mark.slow
def test_replay_under_a_busy_core_slows_but_loses_nothing(recording: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    got: list[tuple[int, float]] = []
    statuses: list[StatusMessage] = []

    def on_pose(m: PoseMessage) -> None:
        got.append((m.seq, time.time_ns() - m.wall_ns))

    hog = subprocess.Popen([sys.executable, "-c", _HOG])
    # The listener listens and the replay connects: the link exists from the replay's first
    # frame. (The other way round, the listener's connect retries back off to 2 s, and a
    # 36-frame replay can start and finish between two of them: nothing received at all.)
    sub = subscribe_poses(on_pose, listen=[ep], device="load", on_status=statuses.append)
    try:
        run = subprocess.run(
            [sys.executable, "-m", "edge.cli", "--replay", str(recording), "--loop",
             "--max-frames", "36", "--mask", "none", "--device-id", "load", "--zenoh-connect",
             ep], cwd=REPO, capture_output=True, text=True, timeout=300, check=False)
        deadline = time.monotonic() + 10
        while len(got) < 36 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        hog.kill()
        hog.wait()
        sub.close()
    assert run.returncode == 0, run.stderr[-2000:]
    assert "replayed 36 frames" in run.stdout  # slowed, not dropped
    assert [s for s, _ in got] == list(range(36))
    assert sub.counters.missed == 0
    assert statuses and max(s.publish_queue for s in statuses) <= 2
    assert all(s.publish_dropped == 0 for s in statuses)
    # poses published before the subscriber linked up arrive late, from the cache; once the
    # stream is live (the first pose under 0.1 s) the delivery latency stays bounded
    lag_s = np.array([lag for _, lag in got]) / 1e9
    live = int(np.argmax(lag_s < 0.1))
    assert lag_s[live] < 0.1, lag_s
    assert np.percentile(lag_s[live:], 95) < 0.5, np.percentile(lag_s[live:], 95)
