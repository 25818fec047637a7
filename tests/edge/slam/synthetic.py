"""Synthetic stereo observations with known poses, for SLAM tests.

A static cloud of 3D points, each with a random ORB-like descriptor and a fixed pyramid level,
is projected into a rectified stereo camera along a known trajectory. An optional subset of
points (an "object") starts moving at a given frame. Keypoint positions get small Gaussian
noise, descriptors a few flipped bits per observation, and some clutter keypoints that belong
to no point are added.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from edge.features.types import Keypoints
from edge.slam.frame import Frame
from edge.slam.geometry import se3_exp, transform_points
from edge.types import RectifiedCamera

CAMERA = RectifiedCamera(752, 480, 458.0, 458.0, 376.0, 240.0, 0.12)


@dataclass
class Scene:
    xyz: NDArray[np.float64]  # (p, 3) at t=0
    descriptors: NDArray[np.uint8]  # (p, 32)
    octave: NDArray[np.int32]  # (p,)
    moving: NDArray[np.bool_]  # (p,) belongs to the object
    object_velocity: NDArray[np.float64]  # (3,) metres per frame once moving
    moves_from: int


def make_scene(
    n_points: int = 2500, seed: int = 0, moving_fraction: float = 0.0, moves_from: int = 10**9,
    object_velocity: tuple[float, float, float] = (0.03, 0.0, 0.0),
) -> Scene:
    rng = np.random.default_rng(seed)
    xyz = rng.uniform([-5.0, -3.5, 2.0], [5.0, 3.5, 9.0], (n_points, 3))
    moving = np.zeros(n_points, bool)
    n_mov = round(moving_fraction * n_points)
    if n_mov:
        # a compact object in the middle of the view, near the camera
        moving[:n_mov] = True
        xyz[:n_mov] = rng.uniform([-1.0, -0.8, 3.0], [1.0, 0.8, 4.5], (n_mov, 3))
    desc = rng.integers(0, 256, (n_points, 32), dtype=np.uint8)
    octave = rng.integers(0, 4, n_points).astype(np.int32)
    return Scene(xyz, desc, octave, moving, np.asarray(object_velocity, float), moves_from)


def trajectory(n_frames: int, step: float = 0.02) -> list[NDArray[np.float64]]:
    """``T_cam_world`` per frame: a forward/sideways drift with a slow turn."""
    out = []
    for i in range(n_frames):
        xi = np.array([-step * i * 0.6, 0.002 * i, -step * i * 0.5, 0.0, 0.004 * i, 0.001 * i])
        out.append(se3_exp(xi))
    return out


def points_at(scene: Scene, index: int) -> NDArray[np.float64]:
    xyz = scene.xyz.copy()
    if index >= scene.moves_from:
        xyz[scene.moving] += scene.object_velocity * (index - scene.moves_from + 1)
    return xyz


def make_frame(
    scene: Scene, index: int, T_cam_world: NDArray[np.float64], *, seed: int = 1,
    noise_px: float = 0.2, clutter: int = 100, stereo: bool = True,
    cam: RectifiedCamera = CAMERA,
) -> tuple[Frame, NDArray[np.int64]]:
    """The frame seen at ``T_cam_world``, and the scene point index per keypoint (-1 clutter)."""
    rng = np.random.default_rng(seed * 100003 + index)
    Xc = transform_points(T_cam_world, points_at(scene, index))
    z = Xc[:, 2]
    zs = np.where(z > 0.1, z, 1.0)
    u = cam.fx * Xc[:, 0] / zs + cam.cx
    v = cam.fy * Xc[:, 1] / zs + cam.cy
    vis = (z > 0.5) & (u >= 2) & (u < cam.width - 2) & (v >= 2) & (v < cam.height - 2)
    idx = np.flatnonzero(vis)
    n = idx.shape[0]
    xy = np.c_[u[idx], v[idx]] + rng.normal(0, noise_px, (n, 2))
    ur = (u[idx] - cam.bf / zs[idx]) + rng.normal(0, noise_px, n)
    desc = scene.descriptors[idx].copy()
    flips = rng.integers(0, 256, (n, 3))
    for c in range(3):
        desc[np.arange(n), flips[:, c] // 8] ^= (1 << (flips[:, c] % 8)).astype(np.uint8)
    octave = scene.octave[idx]
    cxy = rng.uniform([0, 0], [cam.width, cam.height], (clutter, 2))
    all_xy = np.vstack([xy, cxy]).astype(np.float32)
    all_desc = np.vstack([desc, rng.integers(0, 256, (clutter, 32), dtype=np.uint8)])
    all_oct = np.concatenate([octave, rng.integers(0, 4, clutter)]).astype(np.int32)
    m = all_xy.shape[0]
    kps = Keypoints(all_xy, all_oct, np.zeros(m, np.float32), np.ones(m, np.float32), all_desc)
    ur_all = np.concatenate([ur, np.full(clutter, np.nan)])
    if not stereo:
        ur_all[:] = np.nan
    depth = cam.bf / (all_xy[:, 0] - ur_all)
    t_ns = 1_000_000_000 + index * 50_000_000
    frame = Frame(index, t_ns, kps, ur_all, depth, cam)
    return frame, np.concatenate([idx, np.full(clutter, -1)]).astype(np.int64)
