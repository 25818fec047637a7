"""A run through the camera path with ``--record`` replays through ``--replay`` to the same poses.

The camera path is the MYNT EYE source on a side-by-side MJPG video file (what the camera's MJPG
mode sends), so no hardware is needed; the recording is lossless (``--record-encoding png``), so the
replay sees exactly the frames the live run saw.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np

from edge.run_cmd import main
from edge.sources.replay import open_replay
from edge.trajectory import read_tum
from tests.edge.slam.recording_fixture import render


def test_recorded_camera_run_replays_to_the_same_poses(tmp_path: Path) -> None:
    scene = render(tmp_path / "scene", frames=16)
    video = tmp_path / "sbs.avi"
    with open_replay(scene) as src:
        frames = list(src)
    h, w = frames[0].left.shape
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"MJPG"), 20.0, (2 * w, h),
                             isColor=False)
    assert writer.isOpened()
    for f in frames:
        writer.write(np.hstack([f.left, f.right]))
    writer.release()
    calib = tmp_path / "calib.yaml"
    shutil.copy(scene / "calibration.yaml", calib)

    live_traj, rec = tmp_path / "live.txt", tmp_path / "rec"
    assert main(["--camera", "usb", "--camera-index", str(video), "--calib", str(calib),
                 "--record", str(rec), "--record-encoding", "png",
                 "--trajectory", str(live_traj), "--no-publish", "--no-local-ba",
                 "--sync-mapping", "--mask", "none"]) == 0
    replay_traj = tmp_path / "replay.txt"
    assert main(["--replay", str(rec), "--trajectory", str(replay_traj), "--no-publish",
                 "--no-local-ba", "--sync-mapping", "--mask", "none"]) == 0

    live, replay = read_tum(live_traj), read_tum(replay_traj)
    with open_replay(rec) as recorded:
        t_recorded = [f.t_ns for f in recorded]
    assert len(t_recorded) == len(frames)
    assert live.t_ns.tolist() == t_recorded  # every frame tracked, the recording's timestamps
    assert replay.t_ns.tolist() == t_recorded
    np.testing.assert_allclose(replay.positions, live.positions, atol=1e-6)
    # and the camera really moved: the comparison is not between two constant trajectories
    assert np.linalg.norm(live.positions[-1] - live.positions[0]) > 0.01
