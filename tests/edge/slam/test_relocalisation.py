"""Recovery after a loss: relocalisation holds, a new map is announced once, blind frames wait.

The scene is a ring of points around the start and a long strip of points behind it. The camera
maps the front (place A), turns round and travels along the strip (place B: many keyframes, none
sharing a point with A), is blinded for a few frames, and comes back to A. That is a long run
scaled down: ``fps=5`` stands for "the map already has more keyframes than the frame rate" (no
keyframe may then be inserted within ``fps`` frames of a relocalisation) and
``local_keyframes=3`` for "the local window around where tracking was lost does not reach A".
Before the reference keyframe was re-derived after a relocalisation, every second frame at A was
lost again (relocalised, lost, relocalised, ...).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from edge.features.types import Keypoints
from edge.slam.frame import Frame
from edge.slam.local_mapping import LocalMapping, MappingConfig
from edge.slam.map import Map
from edge.slam.stereo_init import StereoInitializer
from edge.slam.tracking import Tracker
from edge.slam.tracking_types import TrackingConfig, TrackingState, TrackResult
from edge.transforms import invert_T, make_T, so3_exp
from tests.edge.slam.synthetic import CAMERA, Scene, make_frame, make_scene

F64 = NDArray[np.float64]
BLIND = None  # a pose entry that stands for a blinded frame


def _ring_and_strip(seed: int = 0, strip_to_x: float = -11.0) -> Scene:
    rng = np.random.default_rng(seed)
    n_ring, n_strip = 3000, 5000
    ang = rng.uniform(-np.pi, np.pi, n_ring)
    r = rng.uniform(3, 8, n_ring)
    ring = np.c_[r * np.sin(ang), rng.uniform(-2.5, 2.5, n_ring), r * np.cos(ang)]
    strip = np.c_[rng.uniform(strip_to_x, 2, n_strip), rng.uniform(-2.5, 2.5, n_strip),
                  rng.uniform(-8, -3, n_strip)]
    n = n_ring + n_strip
    return Scene(np.vstack([ring, strip]), rng.integers(0, 256, (n, 32), dtype=np.uint8),
                 rng.integers(0, 4, n).astype(np.int32), np.zeros(n, bool), np.zeros(3), 10**9)


def _T_cam_world(yaw: float, x: float) -> F64:
    """The camera at ``(x, 0, 0)`` turned by ``yaw`` about the vertical axis."""
    return invert_T(make_T(so3_exp(np.array([0.0, yaw, 0.0])), np.array([x, 0.0, 0.0])))


def _blind_frame(index: int) -> Frame:
    e = np.zeros(0)
    return Frame(index, index * 50_000_000, Keypoints.empty(), e, e, CAMERA)


def _tracker(**cfg: object) -> Tracker:
    m = Map()
    return Tracker(m, StereoInitializer(300), LocalMapping(m, MappingConfig(local_ba=False), None),
                   TrackingConfig(**cfg))  # type: ignore[arg-type]


def _run(tr: Tracker, scenes: list[Scene], poses: list[F64 | None],
         blind: str = "black") -> list[TrackResult]:
    out = []
    for i, T in enumerate(poses):
        if T is None:
            out.append(tr.track(_blind_frame(i), blind=blind))
        else:
            out.append(tr.track(make_frame(scenes[i], i, T)[0]))
    return out


def _away_and_back() -> tuple[list[F64 | None], int]:
    """Poses: A (10), the turn (30), B (80, 10 cm per frame), 3 blind frames, A again (15)."""
    poses: list[F64 | None] = [_T_cam_world(0.0, 0.01 * i) for i in range(10)]
    poses += [_T_cam_world(np.pi * (i + 1) / 30, 0.1) for i in range(30)]
    poses += [_T_cam_world(np.pi, 0.1 - 0.1 * i) for i in range(80)]
    back = len(poses) + 3
    poses += [BLIND] * 3
    poses += [_T_cam_world(0.02 * i, 0.05 + 0.01 * i) for i in range(15)]
    return poses, back


def test_after_a_blackout_at_a_mapped_place_every_frame_is_tracked() -> None:
    scene = _ring_and_strip()
    poses, back = _away_and_back()
    # new_map_after_lost=2 < 3 blind frames: blind frames must not count towards a new map
    tr = _tracker(fps=5.0, local_keyframes=3, new_map_after_lost=2)
    out = _run(tr, [scene] * len(poses), poses)
    assert all(r.state is TrackingState.OK for r in out[:back - 3])
    assert [r.state for r in out[back - 3:back]] == [TrackingState.LOST] * 3
    assert all(r.T_world_cam is None for r in out[back - 3:back])
    # the first frame back relocalises, and every frame after it is tracked, in map 0
    for i in range(back, len(poses)):
        T = poses[i]
        r = out[i]
        assert T is not None and r.state is TrackingState.OK and r.T_world_cam is not None, i
        assert np.linalg.norm(r.T_world_cam[:3, 3] - invert_T(T)[:3, 3]) < 5e-3, i
        assert r.map_id == 0 and r.n_inliers > 300, i
    kinds = dict(tr.change_counts)
    assert kinds == {"initialised": 1, "lost": 1, "relocalised": 1}
    assert [msg for _, msg in tr.state_changes[1:]] == [
        f"tracking lost at frame {back - 3}: image black", f"relocalised at frame {back}"]
    # tracking holds because the reference keyframe is one that sees place A
    assert tr.ref_kf is not None and tr.ref_kf.frame_index < 40


def test_coming_back_somewhere_unmapped_starts_one_new_map_that_tracks() -> None:
    a, b = make_scene(n_points=1500, seed=11), make_scene(n_points=1500, seed=12)
    poses: list[F64 | None] = [_T_cam_world(0.0, 0.01 * i) for i in range(8)]
    poses += [BLIND] * 3
    first_b = len(poses)
    poses += [_T_cam_world(0.005 * i, 0.2 + 0.01 * i) for i in range(12)]
    scenes = [a] * first_b + [b] * (len(poses) - first_b)
    tr = _tracker(new_map_after_lost=4)
    out = _run(tr, scenes, poses)
    # relocalisation fails on 4 frames of B (the blind ones do not count), then map 1 starts
    # at the 4th, from that very frame, and every later frame is tracked in it
    start = first_b + 3
    assert [r.state for r in out[first_b:start]] == [TrackingState.LOST] * 3
    assert [r.map_id for r in out[start:]] == [1] * (len(poses) - start)
    assert all(r.state is TrackingState.OK and r.T_world_cam is not None for r in out[start:])
    assert dict(tr.change_counts) == {"initialised": 1, "lost": 1, "new map": 1}
    announced = [msg for _, msg in tr.state_changes if "map 1" in msg]
    assert len(announced) == 1
    assert announced[0].startswith("lost for 4 frames: map 0 abandoned, starting map 1; "
                                   f"map 1 initialised at frame {start} with ")
    # the new map's motion is the true motion (its origin is the last pose of map 0)
    T0, T1 = poses[start], poses[-1]
    P0, P1 = out[start].T_world_cam, out[-1].T_world_cam
    assert T0 is not None and T1 is not None and P0 is not None and P1 is not None
    rel_true = T1 @ invert_T(T0)
    rel_est = invert_T(P1) @ P0
    np.testing.assert_allclose(rel_est[:3, 3], rel_true[:3, 3], atol=3e-3)


def test_a_frozen_frame_holds_the_state_and_a_black_one_is_a_loss() -> None:
    scene = make_scene(n_points=1500, seed=13)
    tr = _tracker()
    poses = [_T_cam_world(0.0, 0.01 * i) for i in range(8)]
    results = []
    for i, T in enumerate(poses):
        if i == 4:
            results.append(tr.track(_blind_frame(i), blind="frozen"))
        else:
            results.append(tr.track(make_frame(scene, i, T)[0]))
    frozen = results[4]
    assert frozen.state is TrackingState.OK and frozen.T_world_cam is None
    assert all(r.T_world_cam is not None for i, r in enumerate(results) if i != 4)
    assert dict(tr.change_counts) == {"initialised": 1}
    r = tr.track(_blind_frame(8), blind="saturated")
    assert r.state is TrackingState.LOST and r.T_world_cam is None
    assert tr.state_changes[-1] == (8, "tracking lost at frame 8: image saturated")
    # a blind frame while lost is not relocalised with, and changes nothing
    r = tr.track(_blind_frame(9), blind="black")
    assert r.state is TrackingState.LOST and len(tr.state_changes) == 2
