"""Shared helpers for the publish tests: free loopback ports and child processes."""

from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def spawn(*args: str) -> subprocess.Popen[str]:
    """Start ``python -m tests.edge.publish.procs ARGS`` in the repository root."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen(
        [sys.executable, "-m", "tests.edge.publish.procs", *args], cwd=REPO, env=env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_ready(proc: subprocess.Popen[str], timeout_s: float = 10.0) -> None:
    """Wait for the child's "... ready" line (fails the test with its stderr otherwise)."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.1)
        if ready:
            line = proc.stdout.readline()
            if "ready" in line:
                return
            if not line and proc.poll() is not None:
                break
    proc.kill()
    _, err = proc.communicate(timeout=5)
    raise AssertionError(f"child did not get ready: {err[-2000:]}")


def finish(proc: subprocess.Popen[str], timeout_s: float = 30.0) -> None:
    """Wait for a child to exit by itself with status 0."""
    try:
        _, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate(timeout=5)
        raise AssertionError(f"child did not finish in {timeout_s} s: {err[-2000:]}") from None
    assert proc.returncode == 0, err[-2000:]


def stop(proc: subprocess.Popen[str]) -> None:
    """Terminate a child (if still running) and reap it."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate(timeout=5)


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
