"""Turning a :class:`~bench.scenes.catalog.Scene` into ``StereoFrame``s, calibration and metadata.

The world frame of the ground truth is the left camera at the first frame (so the first
``gt_T_world_cam`` is the identity, as a SLAM's own trajectory starts). Frame ``i`` has
``t_ns = i * round(1e9 / rate)``. Sensor noise is seeded per frame and per camera from the
scene seed, so any frame can be rendered alone and gives the same bytes.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from bench.scenes.catalog import PRESETS, Scene
from bench.scenes.geometry import CarriedMotion
from bench.scenes.objects import DYNAMIC_ID
from bench.scenes.render import StereoRenderer, View, to_uint8
from edge.transforms import invert_T
from edge.types import CameraIntrinsics, StereoCalibration, StereoFrame

logger = logging.getLogger(__name__)

GENERATOR = "edge.synth/1"
"""Version of the scene generator: bump it when a change alters the rendered bytes."""


class SequenceRenderer:
    """Renders the frames of one scene, on demand, in any order."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self._stereo = StereoRenderer(scene.camera)
        self.T_world_room = invert_T(scene.T_room_cam(0))

    def views(self, index: int) -> tuple[View, View]:
        """Noise-free left and right views of frame ``index`` (float images, depth, ids)."""
        s = self.scene
        return self._stereo.render(s.placed(index), s.T_room_cam(index), s.light_room)

    def T_world_cam(self, index: int) -> np.ndarray:
        """Ground-truth pose of the left camera at frame ``index`` (4x4 float64)."""
        return self.T_world_room @ self.scene.T_room_cam(index)

    def frame(self, index: int) -> StereoFrame:
        """Frame ``index``: noisy uint8 left/right images, GT dynamic mask and GT pose."""
        p = self.scene.params
        left, right = self.views(index)
        rng_l = np.random.default_rng([p.seed, index, 0, 7])
        rng_r = np.random.default_rng([p.seed, index, 1, 7])
        return StereoFrame(
            index=index,
            t_ns=p.t_ns(index),
            left=to_uint8(left.image, p.noise_sigma, rng_l, p.psf_sigma),
            right=to_uint8(right.image, p.noise_sigma, rng_r, p.psf_sigma),
            gt_mask=np.ascontiguousarray(left.object_id == DYNAMIC_ID),
            gt_T_world_cam=self.T_world_cam(index),
        )

    def frames(self, indices: Iterable[int] | None = None) -> Iterator[StereoFrame]:
        """Frames ``indices`` (default: all), in the order given."""
        for i in range(self.scene.params.frames) if indices is None else indices:
            yield self.frame(i)


def calibration(scene: Scene) -> StereoCalibration:
    """The rectified, distortion-free stereo calibration of the scene's camera."""
    cam = scene.camera
    intr = CameraIntrinsics(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy)
    T_right_left = np.eye(4)
    T_right_left[0, 3] = -cam.baseline_m
    return StereoCalibration(left=intr, right=intr, T_right_left=T_right_left, rectified=True)


def metadata(scene: Scene) -> dict[str, Any]:
    """The ``scene`` block of ``recording.yaml``'s metadata: parameters and motion state.

    ``moving`` has one 0/1 per frame (1: the dynamic object has left its rest pose at that frame);
    ``moves_from_t_ns`` is the timestamp of the last frame at rest: the object moves after it
    (``None`` if it never does); ``first_moving_frame`` is the index of the frame after it.
    """
    p = scene.params
    moving = [
        int(scene.dynamic is not None and scene.dynamic.moving(scene.t_s(i)))
        for i in range(p.frames)
    ]
    block: dict[str, Any] = {
        "generator": GENERATOR,
        "name": p.name,
        "category": p.category,
        "object": p.object_name,
        "dynamic": scene.dynamic is not None,
        "seed": p.seed,
        "preset": p.preset,
        "preset_note": PRESETS[p.preset].note,
        "frames": p.frames,
        "rate_hz": p.rate_hz,
        "baseline_m": p.baseline_m,
        "fx": scene.camera.fx,
        "noise_sigma": p.noise_sigma,
        "psf_sigma": p.psf_sigma,
        "still_fraction": p.still_fraction,
        "moves_from_t_ns": None if scene.moves_from_s is None else round(scene.moves_from_s * 1e9),
        "first_moving_frame": moving.index(1) if 1 in moving else None,
        "moving": moving,
        "world_frame": "left camera at the first frame (OpenCV axes: x right, y down, z forward)",
        "mask": "ground-truth mask marks the dynamic object's visible pixels on every frame",
    }
    if isinstance(scene.dynamic, CarriedMotion):
        rigid = [i for i in range(p.frames) if scene.dynamic.rigid_with_camera(scene.t_s(i))]
        block["rigid_with_camera_from_t_ns"] = p.t_ns(rigid[0]) if rigid else None
    return block
