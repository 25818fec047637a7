"""A stereo camera that starts in front of a close object: the map starts at once from the
static background the masked object leaves, not tens of frames later."""

from __future__ import annotations

from pathlib import Path

from edge.cli import main as slam_main
from edge.trajectory import read_tum
from tests.edge.slam.recording_fixture import render


def test_a_close_masked_object_leaves_enough_background_to_start_at_frame_0(
        tmp_path: Path) -> None:
    # 640x360 hard_dromedary: with the object masked, the first frames have 49-73 stereo points
    # on the background (the dromedary covers much of the view and hides more of it from the
    # right camera); a 100-point rule started no map in these 12 frames
    rec = render(tmp_path / "rec", name="hard_dromedary", frames=12)
    out = tmp_path / "traj.txt"
    assert slam_main(["--replay", str(rec), "--mask", "gt", "--no-publish", "--sync-mapping",
                      "--frontend-processes", "0", "--trajectory", str(out)]) == 0
    assert len(read_tum(out).t_ns) == 12
