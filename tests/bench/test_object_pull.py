"""bench.object_pull: matches on the ground-truth object and the displacement, per frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.object_pull import main, object_pull
from edge.record.outlier_log import ENTRY_DTYPE, OutlierLogFrame, OutlierLogWriter


def _frame(i: int, t: tuple[float, float, float] | None, xy: list[tuple[float, float]],
           inlier: list[bool]) -> OutlierLogFrame:
    e = np.zeros(len(xy), ENTRY_DTYPE)
    if xy:
        e["x"], e["y"] = np.array(xy, np.float32).T
    e["inlier"] = inlier
    T = None
    if t is not None:
        T = np.eye(4)
        T[:3, 3] = t
    return OutlierLogFrame(t_ns=i, frame_index=i, map_id=0, state="ok" if T is not None
                           else "lost", n_keypoints=len(xy), T_world_cam=T, entries=e)


def _gt() -> list[np.ndarray | None]:
    g = np.zeros((10, 20), bool)
    g[:, 10:] = True  # the object: the right half
    return [g, g, g, None]


def test_counts_matches_on_the_object_and_the_displacement_from_the_first_pose() -> None:
    frames = [
        _frame(0, (0, 0, 0), [(2, 2), (15, 3)], [True, True]),
        _frame(1, (0.03, 0.04, 0), [(2, 2), (15, 3), (16, 4), (12.4, 8.6)],
               [True, True, False, True]),  # (12.4, 8.6): nearest pixel (12, 9), on it
        _frame(2, None, [(15, 3)], [True]),            # not tracked: skipped
        _frame(3, (0, 0, 0.01), [(15, 3)], [True]),    # no ground truth there: nothing on it
    ]
    rows = object_pull(frames, _gt())
    assert [r.frame for r in rows] == [0, 1, 3]
    assert (rows[0].matches, rows[0].inliers, rows[0].object_matches,
            rows[0].object_inliers) == (2, 2, 1, 1)
    assert (rows[1].matches, rows[1].inliers, rows[1].object_matches,
            rows[1].object_inliers) == (4, 3, 3, 2)
    assert abs(rows[1].displacement_m - 0.05) < 1e-12
    assert rows[2].object_matches == 0 and abs(rows[2].displacement_m - 0.01) < 1e-12


def test_the_command_reads_a_recording_and_a_log(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    rec = Path(__file__).resolve().parents[2] / "recordings" / "staticcam_dragon"
    from bench.trainer_eval import ground_truth

    gt, _, _ = ground_truth(rec)
    g = gt[5]
    assert g is not None and g.any()
    ys, xs = np.nonzero(g)
    on_obj = (float(xs[0]), float(ys[0]))
    ys0, xs0 = np.nonzero(~g)
    off_obj = (float(xs0[0]), float(ys0[0]))
    log = tmp_path / "o.olog"
    with OutlierLogWriter(log, {"source": str(rec)}) as w:
        for i, t in ((4, 0.0), (5, 0.2)):
            T = np.eye(4)
            T[0, 3] = t
            w.write(t_ns=i, frame_index=i, map_id=0, state="ok", n_keypoints=2, T_world_cam=T,
                    xy=np.array([on_obj, off_obj], np.float32), point_id=np.arange(2),
                    octave=np.zeros(2, int), inlier=np.array([True, True]),
                    stereo=np.array([True, True]))
    assert main([str(rec), str(log), "--top", "1"]) == 0
    out = capsys.readouterr().out
    assert "| 5 | 20.0 cm | 2 | 2 | 1 | 1 |" in out
    assert out.strip().endswith("| 5 | 20.0 cm | 2 | 2 | 1 | 1 |")


def test_a_log_of_another_recording_is_one_clear_error(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    rec = Path(__file__).resolve().parents[2] / "recordings" / "staticcam_dragon"
    log = tmp_path / "o.olog"
    with OutlierLogWriter(log, {"source": "elsewhere"}) as w:
        w.write(t_ns=0, frame_index=500, map_id=0, state="ok", n_keypoints=0,
                T_world_cam=np.eye(4), xy=np.zeros((0, 2), np.float32),
                point_id=np.zeros(0, np.int64), octave=np.zeros(0, int),
                inlier=np.zeros(0, bool), stereo=np.zeros(0, bool))
    assert main([str(rec), str(log)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "o.olog" in err[0] and "another recording" in err[0]
