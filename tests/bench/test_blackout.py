"""``edge-bench blackout``: the recording's three parts, and the score of a run on it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.blackout import BlackoutPlan, score, write_blackout_recording
from bench.scenes.catalog import SceneParams
from edge.errors import InputError
from edge.sources.replay import open_replay
from edge.trajectory import TumWriter, read_tum

PERIOD_NS = 50_000_000


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rec") / "blackout"
    params = SceneParams(name="static_book", preset="640x360")
    return write_blackout_recording(params, BlackoutPlan(frames=4, black=2, revisit=2), out,
                                    encoding="png")


def test_tour_then_black_then_the_start_again(recording: Path) -> None:
    with open_replay(recording) as src:
        frames = [(f.t_ns, f.left.copy(), f.right.copy()) for f in src]
    assert [t for t, _, _ in frames] == [k * PERIOD_NS for k in range(8)]
    assert all(not left.any() and not right.any() for _, left, right in frames[4:6])
    for j in range(2):  # the revisit shows the tour's first frames again, byte for byte
        np.testing.assert_array_equal(frames[6 + j][1], frames[j][1])
        assert frames[j][1].std() > 10  # a real image
    gt = read_tum(recording / "groundtruth.txt")
    assert gt.t_ns.tolist() == [k * PERIOD_NS for k in (0, 1, 2, 3, 6, 7)]  # none when black
    np.testing.assert_array_equal(gt.positions[4:], gt.positions[:2])


def test_score_counts_posed_frames_after_the_blackout(recording: Path, tmp_path: Path) -> None:
    gt = read_tum(recording / "groundtruth.txt")
    T = gt.matrices()
    est = tmp_path / "est.txt"
    with TumWriter(est) as w:
        for i in (0, 1, 2, 3, 5):  # frames 0-3, then frame 7 (the second one after the blackout)
            Ti = T[i].copy()
            Ti[0, 3] += 0.002
            w.write(int(gt.t_ns[i]), Ti)
    s = score(recording, est)
    assert s["frames_after"] == 2 and s["posed_after"] == 1
    assert s["first_posed_after"] == 1 and s["relocalise_ms"] == pytest.approx(50.0)
    assert s["ate_after_m"] == pytest.approx(0.002, abs=1e-6)


def test_score_of_another_recording_is_one_clear_error(tmp_path: Path) -> None:
    (tmp_path / "recording.yaml").write_text("format: edge.recording/1\nmetadata: {}\n")
    with pytest.raises(InputError, match="not a blackout recording"):
        score(tmp_path, tmp_path / "est.txt")
