"""Counting SLAM labels against ground-truth masks (bench.label_quality)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.label_quality import count_log
from edge.record.outlier_log import OutlierLogWriter


def test_counts_matches_on_and_off_the_mask_per_phase(tmp_path: Path) -> None:
    mask = np.zeros((20, 30), bool)
    mask[5:10, 10:20] = True  # the object
    log = tmp_path / "x.olog"
    #            on obj   on obj   background  background  background
    xy = np.array([[12.2, 6.0], [19.4, 9.4], [2.0, 2.0], [25.0, 15.0], [9.4, 7.0]])
    with OutlierLogWriter(log, {"mono": True}) as w:
        for i, inlier in enumerate([
            [True, True, True, True, True],      # frame 0: before it moves
            [False, True, True, False, True],    # frame 1: first moving frame
            [False, False, True, True, True],    # frame 2: a second later (rate 1 Hz)
            [False, False, False, False, False],  # frame 3: lost, not counted
        ]):
            w.write(t_ns=i, frame_index=i, map_id=0, state="lost" if i == 3 else "ok",
                    n_keypoints=9, T_world_cam=np.eye(4), xy=xy, point_id=np.arange(5),
                    octave=np.zeros(5, np.int32), inlier=np.array(inlier),
                    stereo=np.zeros(5, bool))
    c = count_log(log, {i: mask for i in range(4)}, first_moving=1, rate_hz=1.0)
    assert (c["before"].frames, c["before"].obj, c["before"].obj_out) == (1, 2, 0)
    assert (c["before"].bg, c["before"].bg_out) == (3, 0)
    assert (c["first 1 s"].frames, c["first 1 s"].obj_out, c["first 1 s"].bg_out) == (1, 1, 1)
    assert (c["after"].frames, c["after"].obj, c["after"].obj_out) == (2, 4, 3)
    assert (c["after"].bg, c["after"].bg_out) == (6, 1)
    assert c["after"].row()["obj_out_pct"] == 75.0
