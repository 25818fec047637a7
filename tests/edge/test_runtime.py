"""EdgeRuntime on a short rendered recording: poses, labels, masks, summary."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from edge.calib.rectify import Rectifier
from edge.mask.base import NullMask
from edge.mask.filter import dynamic_at
from edge.mask.gt import GroundTruthMask
from edge.record.outlier_log import OutlierLogReader, OutlierLogWriter
from edge.runtime import EdgeRuntime, RuntimeConfig
from edge.slam.tracking_types import TrackingState
from edge.sources.replay import open_replay
from tests.edge.slam.recording_fixture import render


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return render(tmp_path_factory.mktemp("rec") / "easy_dragon")


def _run(rec: Path, mask: str, log: Path | None, **cfg: object):
    src = open_replay(rec)
    writer = None
    if log is not None:
        writer = OutlierLogWriter(log, {"source": str(rec)})
    rt = EdgeRuntime(
        Rectifier(src.calibration, src.rectification),
        GroundTruthMask(rec) if mask == "gt" else NullMask(),
        RuntimeConfig(**cfg),  # type: ignore[arg-type]
        outlier_log=writer,
    )
    frames = list(src)
    try:
        results = [rt.process(f) for f in frames]
    finally:
        rt.close()
        if writer is not None:
            writer.close()
    return rt, frames, results


def test_stereo_tracks_every_frame_close_to_ground_truth(recording: Path, tmp_path: Path) -> None:
    rt, frames, results = _run(recording, "none", tmp_path / "o.log")
    assert [r.state for r in results] == [TrackingState.OK] * len(frames)
    for f, r in zip(frames, results, strict=True):
        assert f.gt_T_world_cam is not None and r.T_world_cam is not None
        # the scene's world frame is the first left camera, as is the SLAM's: no alignment
        assert np.linalg.norm(r.T_world_cam[:3, 3] - f.gt_T_world_cam[:3, 3]) < 0.01
    s = rt.summary()
    assert s["frames"] == len(frames) and s["tracked"] == len(frames)
    assert s["keyframes"] >= 1 and s["map_points"] > 100
    assert {"rectify", "mask", "extract", "match", "track", "publish", "log"} <= set(
        s["stage_ms"])


def test_outlier_log_holds_every_match_of_every_frame(recording: Path, tmp_path: Path) -> None:
    log = tmp_path / "o.log"
    _, frames, results = _run(recording, "none", log)
    got = OutlierLogReader(log).frames()
    assert [g.t_ns for g in got] == [f.t_ns for f in frames]
    for g, r in zip(got, results, strict=True):
        assert g.entries.shape[0] == r.n_matches
        assert int(g.inlier.sum()) == r.n_inliers
        assert len(set(g.point_id.tolist())) == g.entries.shape[0]  # one keypoint per point
        assert (g.point_id >= 0).all()
        assert g.T_world_cam is not None


def test_gt_mask_removes_every_keypoint_on_the_object(recording: Path, tmp_path: Path) -> None:
    log = tmp_path / "o.log"
    _, frames, _ = _run(recording, "gt", log)
    got = OutlierLogReader(log).frames()
    on_object = 0
    for g, f in zip(got, frames, strict=True):
        assert f.gt_mask is not None
        on_object += int(dynamic_at(g.xy, f.gt_mask).sum())
    assert on_object == 0
    # and without the mask the object does get matched (so the check above means something)
    _run(recording, "none", log)
    got = OutlierLogReader(log).frames()
    assert sum(int(dynamic_at(g.xy, f.gt_mask).sum()) for g, f in zip(got, frames, strict=True)
               if f.gt_mask is not None) > 0


def test_inline_mapping_gives_the_same_kind_of_result(recording: Path) -> None:
    rt, _, results = _run(recording, "none", None, threaded_mapping=False)
    assert all(r.T_world_cam is not None for r in results)
    assert rt.summary()["mapping"]["keyframes"] == rt.summary()["keyframes"]


@pytest.mark.parametrize("read_ahead", [2, 0])
def test_pipelined_stream_gives_exactly_the_results_of_process(
    recording: Path, read_ahead: int
) -> None:
    def runtime() -> EdgeRuntime:
        src = open_replay(recording)
        return EdgeRuntime(Rectifier(src.calibration, src.rectification), NullMask(),
                           RuntimeConfig(threaded_mapping=False))

    a, b = runtime(), runtime()
    try:
        one = [a.process(f) for f in open_replay(recording)]
        two = list(b.process_stream(open_replay(recording), read_ahead))
    finally:
        a.close()
        b.close()
    assert [r.t_ns for r in one] == [r.t_ns for r in two]
    for r1, r2 in zip(one, two, strict=True):
        assert r1.T_world_cam is not None and r2.T_world_cam is not None
        np.testing.assert_array_equal(r1.T_world_cam, r2.T_world_cam)
        assert r1.n_inliers == r2.n_inliers
    assert "read" in two[0].timings_ms


@pytest.mark.parametrize(("mono", "mask"), [(False, "gt"), (True, "none")])
def test_frontend_processes_give_exactly_the_results_of_the_in_process_front_end(
    recording: Path, mono: bool, mask: str
) -> None:
    """Two worker processes extract and match whole frames (with the mask's keypoints dropped
    there); every pose, inlier count and keypoint is the one the threads give."""
    def runtime(procs: int) -> EdgeRuntime:
        src = open_replay(recording)
        return EdgeRuntime(Rectifier(src.calibration, src.rectification),
                           GroundTruthMask(recording) if mask == "gt" else NullMask(),
                           RuntimeConfig(mono=mono, threaded_mapping=False,
                                         frontend_processes=procs))

    a, b = runtime(0), runtime(2)
    try:
        one = [a.process(f) for f in open_replay(recording)]
        two = list(b.process_stream(open_replay(recording)))
        s = b.summary()
    finally:
        a.close()
        b.close()
    assert [r.t_ns for r in one] == [r.t_ns for r in two]
    tracked = sum(r.T_world_cam is not None for r in two) + sum(len(r.recovered) for r in two)
    assert tracked >= len(two) - 2  # mono: the frames before its map exist are recovered
    for r1, r2 in zip(one, two, strict=True):
        assert r1.state == r2.state and r1.n_keypoints == r2.n_keypoints
        assert r1.n_inliers == r2.n_inliers
        if r1.T_world_cam is not None or r2.T_world_cam is not None:
            np.testing.assert_array_equal(r1.T_world_cam, r2.T_world_cam)
        assert len(r1.recovered) == len(r2.recovered)
    assert s["frontend_processes"] == 2 and "front_wait" in s["stage_ms"]
    assert s["stage_ms"]["extract"] > 0


def test_a_stream_stopped_early_leaves_the_front_end_processes_usable(recording: Path) -> None:
    src = open_replay(recording)
    rt = EdgeRuntime(Rectifier(src.calibration, src.rectification), NullMask(),
                     RuntimeConfig(threaded_mapping=False, frontend_processes=1))
    try:
        for _ in range(4):  # each stream stops with frames read ahead and not tracked
            stream = rt.process_stream(open_replay(recording))
            assert next(stream).T_world_cam is not None
            stream.close()
        assert len(list(rt.process_stream(open_replay(recording)))) == len(src)
    finally:
        rt.close()


def test_each_kernel_is_compiled_once_for_the_types_the_runtime_gives_it(
        recording: Path) -> None:
    # the warm-ups before the first frame must compile what the frames then call: a second
    # signature would be a compile (seconds) in the middle of a run
    from edge import jit
    from edge.features import rbrief, stereo_match
    from edge.slam import matching, optimizer

    assert jit.AVAILABLE
    _, _, results = _run(recording, "none", None, threaded_mapping=False, frontend_processes=0)
    assert all(r.state == TrackingState.OK for r in results)
    kernels = {"rbrief": rbrief._rbrief, "stereo": stereo_match._zero_mean_ssd_kernel,
               "search": matching._search_kernel, "pose": optimizer._optimize_pose_kernel}
    for name, k in kernels.items():
        assert len(k.signatures) == 1, (name, k.signatures)
