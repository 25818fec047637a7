"""SIGTERM / SIGINT leave trajectory and recording complete: a real subprocess is signalled."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from edge.sources.recording import RecordingReader
from edge.sources.shutdown import StopFlag, handle_shutdown_signals, until_stopped
from edge.trajectory import read_tum
from tests.edge.sources.endless_capture import PERIOD
from tests.edge.sources.sbs_video import WIDTH, sbs_frame

REPO = Path(__file__).parents[3]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_cleanly_and_files_are_complete(tmp_path: Path, sig: signal.Signals) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    child = subprocess.Popen([sys.executable, "-m", "tests.edge.sources.shutdown_child",
                              str(tmp_path)], cwd=REPO, env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready"
        time.sleep(0.15)  # let it run on between frames
        child.send_signal(sig)
        _, err = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 0, err
    found = re.search(r"stopped by (\w+) after (\d+) frames", err)
    assert found, err
    assert found.group(1) == sig.name
    n = int(found.group(2))
    assert n > 5

    reader = RecordingReader(tmp_path / "rec")
    traj = read_tum(tmp_path / "traj.txt")
    assert len(reader) == n and len(traj) == n
    frames = list(reader)
    assert [f.index for f in frames] == list(range(n))
    np.testing.assert_array_equal(np.array([f.t_ns for f in frames]), traj.t_ns)
    for f in frames:  # png is lossless: exactly what the camera path delivered
        expected = sbs_frame(f.index % PERIOD)
        np.testing.assert_array_equal(f.left, expected[:, :WIDTH])
        np.testing.assert_array_equal(f.right, expected[:, WIDTH:])
    reader.close()


def test_first_signal_sets_the_flag_second_interrupts() -> None:
    # what the handlers replace is put back (SIGINT is ignored, not Python's handler, when the
    # tests were started in the background by a script)
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    with handle_shutdown_signals() as stop:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.requested and stop.reason == "SIGTERM"
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
    assert {sig: signal.getsignal(sig) for sig in before} == before


def test_until_stopped_ends_after_the_item_in_progress() -> None:
    stop = StopFlag()
    seen = []
    for i in until_stopped(range(100), stop):
        seen.append(i)
        if i == 3:
            stop.request("test")
    assert seen == [0, 1, 2, 3]
    assert list(until_stopped(range(5), stop)) == []


def test_even_sigkill_leaves_a_recording_readable_up_to_its_last_complete_frame(
        tmp_path: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    child = subprocess.Popen([sys.executable, "-m", "tests.edge.sources.shutdown_child",
                              str(tmp_path)], cwd=REPO, env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.DEVNULL, text=True)
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready"
        time.sleep(0.1)
        child.kill()  # no handler runs: whatever was flushed is all there is
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
    with RecordingReader(tmp_path / "rec") as reader:
        frames = list(reader)
    assert len(frames) >= 5
    for f in frames:
        expected = sbs_frame(f.index % PERIOD)
        np.testing.assert_array_equal(f.left, expected[:, :WIDTH])
        np.testing.assert_array_equal(f.right, expected[:, WIDTH:])
    assert len(read_tum(tmp_path / "traj.txt")) >= len(frames) - 1
