"""Each scene category has the property that defines it in the paper."""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pytest

from bench.scenes.catalog import (
    DYNAMIC_OBJECTS,
    HELD_OUT_OBJECTS,
    SCENE_NAMES,
    SceneParams,
    build_scene,
)
from bench.scenes.geometry import CarriedMotion
from bench.scenes.sequence import SequenceRenderer, metadata
from edge.transforms import invert_T

DYNAMIC_SCENES = [n for n in SCENE_NAMES if n != "static_book"]
FRAMES = 120


def _params(name: str, **kw: float) -> SceneParams:
    return SceneParams(name, frames=FRAMES, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", DYNAMIC_SCENES)
def test_every_dynamic_object_is_still_first_then_moves(name: str) -> None:
    scene = build_scene(_params(name))
    assert scene.dynamic is not None and scene.moves_from_s is not None
    meta = metadata(scene)
    first = meta["first_moving_frame"]
    assert first >= 0.3 * FRAMES  # long enough for a SLAM to map it
    rest = scene.dynamic.pose(0.0)
    poses = [scene.dynamic.pose(scene.t_s(i)) for i in range(FRAMES)]
    for i in range(first):
        np.testing.assert_array_equal(poses[i], rest)
        assert meta["moving"][i] == 0
    assert all(meta["moving"][first:])
    assert all(not np.array_equal(poses[i], rest) for i in range(first, FRAMES))
    assert np.linalg.norm(poses[-1][:3, 3] - rest[:3, 3]) > 0.03
    assert meta["moves_from_t_ns"] == round(scene.moves_from_s * 1e9)
    assert meta["moves_from_t_ns"] == scene.params.t_ns(first - 1)


def _camera_speeds(name: str) -> tuple[float, float]:
    """Mean translation speed (m/s) and rotation rate (deg/s) of the GT camera."""
    scene = build_scene(_params(name))
    poses = [scene.T_room_cam(i) for i in range(FRAMES)]
    dt = 1.0 / scene.params.rate_hz
    v = [np.linalg.norm(b[:3, 3] - a[:3, 3]) / dt for a, b in itertools.pairwise(poses)]
    w = [
        np.degrees(np.arccos(np.clip((np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2, -1, 1))) / dt
        for a, b in itertools.pairwise(poses)
    ]
    return float(np.mean(v)), float(np.max(w))


@pytest.mark.parametrize("name", ["static_book", "easy_car", "hard_dragon", "veryhard_car"])
def test_moving_cameras_move_like_a_handheld_camera(name: str) -> None:
    speed, max_rate = _camera_speeds(name)
    assert 0.05 <= speed <= 0.4
    assert max_rate <= 15.0


def test_static_book_mask_is_all_zero_while_the_camera_moves() -> None:
    scene = build_scene(_params("static_book"))
    assert scene.dynamic is None and metadata(scene)["moving"] == [0] * FRAMES
    renderer = SequenceRenderer(scene)
    for i in (0, 60, 119):
        frame = renderer.frame(i)
        assert frame.gt_mask is not None and not frame.gt_mask.any()
    # The book is close: a good part of the view is nearer than 1 m (over-segmentation bait).
    left, _ = renderer.views(60)
    assert (left.inv_depth > 1.0).mean() > 0.05
    speed, _ = _camera_speeds("static_book")
    assert speed > 0.05


@pytest.mark.parametrize("obj", DYNAMIC_OBJECTS)
def test_staticcam_camera_never_moves(obj: str) -> None:
    renderer = SequenceRenderer(build_scene(_params(f"staticcam_{obj}")))
    first = renderer.T_world_cam(0)
    np.testing.assert_allclose(first, np.eye(4), atol=1e-12)
    for i in range(FRAMES):
        np.testing.assert_array_equal(renderer.T_world_cam(i), first)


@pytest.mark.parametrize("obj", DYNAMIC_OBJECTS)
def test_veryhard_object_is_rigid_with_the_moving_camera(obj: str) -> None:
    scene = build_scene(_params(f"veryhard_{obj}"))
    assert isinstance(scene.dynamic, CarriedMotion)
    rigid = [i for i in range(FRAMES) if scene.dynamic.rigid_with_camera(scene.t_s(i))]
    assert len(rigid) > 0.5 * FRAMES  # "for most of the sequence"
    rel = [invert_T(scene.T_room_cam(i)) @ scene.dynamic.pose(scene.t_s(i)) for i in rigid]
    for T in rel:
        np.testing.assert_allclose(T, rel[0], atol=1e-9)
    centres = np.array([scene.T_room_cam(i)[:3, 3] for i in rigid])
    assert np.linalg.norm(np.diff(centres, axis=0), axis=1).sum() > 0.2  # the camera moves
    # It is very close: nearer than 0.6 m.
    assert rel[0][2, 3] < 0.6


def _object_share(name: str, indices: list[int]) -> tuple[list[float], list[float]]:
    """Per frame: the object's share of the image and of the FAST(20) corners (left image)."""
    renderer = SequenceRenderer(build_scene(_params(name)))
    fast = cv2.FastFeatureDetector.create(20, True)
    area, corners = [], []
    for i in indices:
        frame = renderer.frame(i)
        assert frame.gt_mask is not None
        kps = fast.detect(frame.left)
        on = [frame.gt_mask[round(k.pt[1]), round(k.pt[0])] for k in kps]
        area.append(float(frame.gt_mask.mean()))
        corners.append(float(np.mean(on)))
    return area, corners


@pytest.mark.parametrize("cat", ["hard", "veryhard", "staticcam"])
@pytest.mark.parametrize("obj", [*DYNAMIC_OBJECTS, *HELD_OUT_OBJECTS])
def test_close_object_carries_most_corners_while_it_moves(cat: str, obj: str) -> None:
    area, corners = _object_share(f"{cat}_{obj}", [70, 110])
    assert min(corners) > 0.5  # consensus inversion: the object outvotes the background
    assert min(area) > 0.2


@pytest.mark.parametrize("obj", [*DYNAMIC_OBJECTS, *HELD_OUT_OBJECTS])
def test_easy_object_covers_a_small_part(obj: str) -> None:
    area, corners = _object_share(f"easy_{obj}", [70, 110])
    assert min(area) > 0.002 and max(area) < 0.05
    assert max(corners) < 0.3
