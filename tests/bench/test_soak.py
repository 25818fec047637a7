"""A short soak (the 30-minute one is in BENCHMARKS.md): the loop publishes without loss or a
growing queue, and the tool writes its samples, summary and plot."""

from __future__ import annotations

import json
import socket
from pathlib import Path

from bench.soak import main

REC = Path(__file__).resolve().parents[2] / "recordings" / "hard_dragon"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_short_soak_loses_nothing_and_keeps_the_queue_short(tmp_path: Path) -> None:
    out = tmp_path / "soak"
    assert main([str(REC), "--minutes", "0.5", "--interval", "2", "--out", str(out),
                 "--port", str(_free_port())]) == 0
    samples = json.loads((out / "soak.json").read_text())
    assert len(samples) >= 8
    live = [s for s in samples if s["rss_mb"] is not None]
    assert len(live) >= 8 and all(s["rss_mb"] > 0 for s in live)
    poses = [s["poses_received"] for s in samples]
    assert poses == sorted(poses) and poses[-1] > 0  # the loop keeps publishing
    assert all(s["missed"] == 0 for s in samples)
    queues = [s["publish_queue"] for s in samples if s["publish_queue"] is not None]
    assert queues and max(queues) <= 2
    summary = json.loads((out / "soak_summary.json").read_text())
    assert summary["missed"] == 0 and summary["exit"] == 0
    assert (out / "soak.png").stat().st_size > 0
