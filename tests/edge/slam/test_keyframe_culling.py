"""Keyframe culling (ORB-SLAM2's rule), the cap as last resort, and interruptible local BA."""

from __future__ import annotations

import threading
import time

import numpy as np

from edge.slam.bundle_adjustment import solve_schur
from edge.slam.geometry import se3_exp
from edge.slam.keyframe import KeyFrame
from edge.slam.keyframe_culling import redundant_keyframes
from edge.slam.local_mapping import LocalMapping, MappingConfig
from edge.slam.map import Map
from tests.edge.slam.synthetic import make_frame, make_scene


def _map_of(scene, poses, *, share: float = 1.0, seed0: int = 0):  # type: ignore[no-untyped-def]
    """Stereo keyframes at ``poses``; every scene point seen by the first keyframe becomes a
    map point observed by every keyframe that sees it."""
    m = Map()
    kfs, pids = [], []
    for i, T in enumerate(poses):
        f, pid = make_frame(scene, 0, T, noise_px=0.0, seed=seed0 + i)
        f.T_cam_world = T
        kf = KeyFrame.from_frame(m.new_keyframe_id(), f)
        m.add_keyframe(kf)
        kfs.append(kf)
        pids.append(pid)
    k0 = np.flatnonzero(pids[0] >= 0)
    k0 = k0[: int(share * k0.shape[0])]
    rows = m.create_stereo_points(kfs[0], k0)
    row_of = dict(zip(pids[0][k0].tolist(), rows.tolist(), strict=True))
    for kf, pid in zip(kfs[1:], pids[1:], strict=True):
        for k in np.flatnonzero(pid >= 0).tolist():
            r = row_of.get(int(pid[k]))
            if r is not None:
                m.add_observation(r, kf, k)
    for kf in kfs:
        m.update_covisibility(kf)
    return m, kfs


def test_keyframes_seeing_what_others_see_are_redundant_the_first_never() -> None:
    """Six keyframes a centimetre apart, seeing the same points at the same scale: the first
    stays and the newest is the one asking; of the four others, tested in turn as if the
    ones before were gone, three go (the last would leave only 2 other observers)."""
    scene = make_scene(n_points=1500, seed=51)
    poses = [se3_exp(np.array([0.01 * i, 0.0, 0.0, 0.0, 0.0, 0.0])) for i in range(6)]
    m, kfs = _map_of(scene, poses)
    gone = redundant_keyframes(m, kfs[-1], mono=False, close_depth_m=4.2)
    assert kfs[0].id not in gone and kfs[-1].id not in gone
    assert len(gone) == 3
    # ...but not one that also holds points of its own: here half its points only it sees
    m2, kfs2 = _map_of(scene, poses, share=0.5)
    lone = kfs2[1]
    own = np.flatnonzero((lone.point_rows < 0) & np.isfinite(lone.depth_m) & (lone.depth_m > 0))
    assert own.shape[0] > 0.4 * int((lone.point_rows >= 0).sum())
    m2.create_stereo_points(lone, own)
    gone2 = redundant_keyframes(m2, kfs2[-1], mono=False, close_depth_m=4.2)
    assert lone.id not in gone2 and len(gone2) == 3  # the three others still go


def test_local_mapping_culls_redundant_keyframes_before_the_cap() -> None:
    scene = make_scene(n_points=1500, seed=53)
    poses = [se3_exp(np.array([0.01 * i, 0.0, 0.0, 0.0, 0.0, 0.0])) for i in range(6)]
    m, kfs = _map_of(scene, poses)
    mapper = LocalMapping(m, MappingConfig(local_ba=False, max_keyframes=200), None)
    mapper.process_keyframe(kfs[-1])
    assert mapper.stats.keyframes_culled == 3 and mapper.stats.keyframes_forgotten == 0
    assert len(m.keyframes) == 3 and kfs[0].id in m.keyframes and kfs[-1].id in m.keyframes
    # culled keyframes leave no observation behind
    for r in np.flatnonzero(m.points.alive[: m.points.size]).tolist():
        assert set(m.points.observations[r]) <= set(m.keyframes)
    # the cap remains, as the last resort
    m, kfs = _map_of(scene, poses)
    mapper = LocalMapping(m, MappingConfig(local_ba=False, cull_keyframes=False,
                                           max_keyframes=3, ba_window=1), None)
    mapper.process_keyframe(kfs[-1])
    assert len(m.keyframes) == 3 and mapper.stats.keyframes_forgotten == 3


def test_solver_stops_when_asked_and_keeps_what_it_reached() -> None:
    from tests.edge.slam.synthetic import CAMERA
    from tests.edge.slam.test_bundle_adjustment import _problem

    problem, truth, _ = _problem(noise=0.3, n_out=0)
    full = solve_schur(problem, CAMERA)
    none = solve_schur(problem, CAMERA, should_stop=lambda: True)
    assert none.interrupted and not full.interrupted
    np.testing.assert_array_equal(none.poses, problem.poses)  # no step taken
    calls = iter(range(100))
    part = solve_schur(problem, CAMERA, should_stop=lambda: next(calls) >= 1)  # one step
    assert part.interrupted

    def err(poses: np.ndarray) -> float:
        return float(np.abs(poses - truth).max())

    assert err(full.poses) < 0.2 * err(problem.poses)
    assert err(part.poses) < 0.5 * err(problem.poses)  # the step it took is kept


def test_a_queued_keyframe_interrupts_the_running_local_ba() -> None:
    """Threaded mapping: while BA runs on one keyframe, tracking queues the next; the BA's
    stop request turns True, and mapping goes on with the new keyframe."""
    scene = make_scene(n_points=1500, seed=54)
    poses = [se3_exp(np.array([0.1 * i, 0.0, 0.0, 0.0, 0.0, 0.0])) for i in range(3)]
    m, kfs = _map_of(scene, poses[:2])
    started = threading.Event()
    seen: list[bool] = []

    def slow_ba(slam_map, kf, should_stop=None):  # type: ignore[no-untyped-def]
        started.set()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 10.0:  # a long BA unless told to stop
            if should_stop is not None and should_stop():
                seen.append(True)
                return
            time.sleep(0.005)
        seen.append(False)

    mapper = LocalMapping(m, MappingConfig(cull_keyframes=False), slow_ba)
    mapper.start()
    t0 = time.monotonic()
    mapper.insert_keyframe(kfs[1])
    assert started.wait(5.0)
    f, _ = make_frame(scene, 0, poses[2], noise_px=0.0, seed=7)
    f.T_cam_world = poses[2]
    kf3 = KeyFrame.from_frame(m.new_keyframe_id(), f)
    with m.lock:
        m.add_keyframe(kf3)
    mapper.insert_keyframe(kf3)
    mapper.stop()
    assert time.monotonic() - t0 < 8.0
    assert seen[0] is True
    assert mapper.stats.ba_interrupted >= 1 and mapper.stats.keyframes == 2


def test_tracking_interrupts_the_local_ba_when_it_wants_a_keyframe_mapping_cannot_take() -> None:
    from edge.slam.stereo_init import StereoInitializer
    from edge.slam.tracking import Tracker
    from edge.slam.tracking_types import TrackingConfig
    from tests.edge.slam.synthetic import trajectory

    class BusyMapping:
        """Takes the first keyframe, then always reports a full queue."""

        def __init__(self, m: Map) -> None:
            self.inner = LocalMapping(m, MappingConfig(local_ba=False), None)
            self.interrupts = 0

        def insert_keyframe(self, kf: KeyFrame) -> None:
            self.inner.insert_keyframe(kf)

        def is_idle(self) -> bool:
            return False

        def queue_size(self) -> int:
            return 3

        def interrupt_ba(self) -> None:
            self.interrupts += 1

    scene = make_scene(seed=55)
    m = Map()
    busy = BusyMapping(m)
    tr = Tracker(m, StereoInitializer(300), busy, TrackingConfig())
    wanted_at = None
    for i, T in enumerate(trajectory(40, step=0.05)):
        tr.track(make_frame(scene, i, T)[0])
        if busy.interrupts and wanted_at is None:
            wanted_at = i
    assert len(m.keyframes) == 1 and wanted_at is not None and wanted_at >= 20


def test_interrupt_request_stops_the_running_local_ba() -> None:
    scene = make_scene(n_points=1500, seed=56)
    m, kfs = _map_of(scene, [np.eye(4), se3_exp(np.array([0.1, 0, 0, 0, 0, 0]))])
    started = threading.Event()
    seen: list[bool] = []

    def slow_ba(slam_map, kf, should_stop=None):  # type: ignore[no-untyped-def]
        started.set()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 10.0:
            if should_stop is not None and should_stop():
                seen.append(True)
                return
            time.sleep(0.005)
        seen.append(False)

    mapper = LocalMapping(m, MappingConfig(cull_keyframes=False), slow_ba)
    mapper.start()
    mapper.insert_keyframe(kfs[1])
    assert started.wait(5.0)
    mapper.interrupt_ba()
    mapper.stop()
    assert seen == [True] and mapper.stats.ba_interrupted == 1
