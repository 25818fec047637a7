"""``edge-slam --replay`` on a recording with a blackout, then a mapped view, as a user runs it.

The recording: 10 rendered frames of a room, 3 black frames (the lens covered), one saturated
frame, then the view of frame 3 again (already mapped), that same frame once more (a frozen
stream: the same bytes), and frames 4..9 again. Every frame from the first one back must have
a pose except the frozen one, close to the ground truth; the summary must say what the blind
frames were and list the state changes compactly: lost, relocalised.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from bench.scenes.catalog import SceneParams, build_scene
from bench.scenes.sequence import SequenceRenderer, calibration
from edge.record.outlier_log import OutlierLogReader
from edge.record.writer import RecordingWriter
from edge.run_cmd import main
from edge.trajectory import read_tum
from edge.types import StereoFrame

PERIOD_NS = 50_000_000


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    params = SceneParams(name="static_book", preset="640x360", frames=125)
    scene = build_scene(params)
    renderer = SequenceRenderer(scene)
    views = [renderer.frame(i) for i in range(10)]
    cam = scene.camera
    black = np.zeros((cam.height, cam.width), np.uint8)
    white = np.full((cam.height, cam.width), 255, np.uint8)
    seq: list[StereoFrame | tuple[np.ndarray, np.ndarray]] = [
        *views, (black, black), (black, black), (black, black), (white, white),
        views[3], views[3], *views[4:],
    ]
    out = tmp_path_factory.mktemp("rec") / "blackout"
    with RecordingWriter(out, calibration(scene), encoding="png", rate_hz=20.0) as w:
        for k, item in enumerate(seq):
            if isinstance(item, StereoFrame):
                w.write(dataclasses.replace(item, index=k, t_ns=k * PERIOD_NS))
            else:
                w.write(StereoFrame(k, k * PERIOD_NS, item[0], item[1]))
    return out


def test_blackout_then_a_mapped_view_tracks_every_real_frame(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    traj, log = tmp_path / "t.txt", tmp_path / "o.log"
    assert main(["--replay", str(recording), "--trajectory", str(traj), "--outlier-log",
                 str(log), "--no-publish", "--mask", "none"]) == 0
    est = read_tum(traj)
    posed = (est.t_ns // PERIOD_NS).tolist()
    # 0-9 tracked; 10-13 blind; 14 relocalised; 15 frozen (no pose); 16-21 tracked
    assert posed == [*range(10), 14, *range(16, 22)]
    gt = read_tum(recording / "groundtruth.txt")
    gt_by_t = {int(t): p for t, p in zip(gt.t_ns.tolist(), gt.positions, strict=True)}
    for t, p in zip(est.t_ns.tolist(), est.positions, strict=True):
        assert np.linalg.norm(p - gt_by_t[int(t)]) < 0.01, t
    out = capsys.readouterr().out
    assert ("no image information (not tracked): 5 frames (black 3, saturated 1, frozen 1): "
            "frames black 10-12, saturated 13, frozen 15") in out
    assert "state changes: 3 (initialised 1, lost 1, relocalised 1)" in out
    lines = out.splitlines()
    i = next(k for k, line in enumerate(lines) if "state changes:" in line)
    assert lines[i + 2].strip() == "tracking lost at frame 10: image black"
    assert lines[i + 3].strip() == "relocalised at frame 14"
    assert f"tracked    {len(posed)} / 22 frames" in out
    # the outlier log has one record per input frame; blind ones carry no match
    recs = OutlierLogReader(log).frames()
    assert len(recs) == 22
    assert [r.state for r in recs[10:16]] == ["lost"] * 4 + ["ok", "ok"]
    assert all(r.entries.shape[0] == 0 and r.T_world_cam is None for r in recs[10:14])
    assert recs[15].entries.shape[0] == 0 and recs[15].T_world_cam is None
