"""Small synthetic inputs for the trainer's steps, with answers known by construction."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from edge.record.outlier_log import ENTRY_DTYPE, OutlierLogFrame
from edge.transforms import so3_exp
from training_offline.harvest import Harvest

W, H = 640, 360
K = np.array([[400.0, 0.0, 320.0], [0.0, 400.0, 180.0], [0.0, 0.0, 1.0]])


def log_frame(i: int, xy: NDArray[np.floating], inlier: NDArray[np.bool_],
              T: NDArray[np.float64] | None = None, map_id: int = 0) -> OutlierLogFrame:
    e = np.zeros(xy.shape[0], ENTRY_DTYPE)
    e["x"], e["y"] = xy[:, 0], xy[:, 1]
    e["point_id"] = np.arange(xy.shape[0])
    e["inlier"] = inlier
    return OutlierLogFrame(t_ns=i * 50_000_000, frame_index=i, map_id=map_id,
                           state="ok" if T is not None else "lost", n_keypoints=xy.shape[0],
                           T_world_cam=T, entries=e)


def rotating_poses(n: int, deg_per_frame: float) -> NDArray[np.float64]:
    """``(n, 4, 4)`` camera poses turning about the y axis (pure rotation)."""
    T = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        T[i, :3, :3] = so3_exp(np.array([0.0, np.deg2rad(deg_per_frame * i), 0.0]))
    return T


def project(T_world_cam: NDArray[np.float64], dirs_world: NDArray[np.float64]
            ) -> NDArray[np.float64]:
    """Pixels of world directions seen by a camera at the origin with rotation ``T``."""
    d = dirs_world @ T_world_cam[:3, :3]  # R^T d, row-wise
    p = d @ K.T
    return p[:, :2] / p[:, 2:3]


def consensus_scene(n: int = 40, onset: int | None = 20, deg_per_frame: float = 0.0,
                    seed: int = 0, bg_outlier_rate: float = 0.05,
                    box: tuple[int, int, int, int] = (400, 120, 470, 190)
                    ) -> tuple[Harvest, NDArray[np.bool_]]:
    """A harvest where a mapped object's points (inside ``box`` on frame 0) turn into outliers
    at ``onset`` (None: never), among background points with random outliers; the camera
    rotates ``deg_per_frame``. Returns the harvest and the per-point "moving" flags (the
    object's points from the onset on)."""
    rng = np.random.default_rng(seed)
    T = rotating_poses(n, deg_per_frame)
    bg_px = np.c_[rng.uniform(0, W, 400), rng.uniform(0, H, 400)]
    x0, y0, x1, y1 = box
    obj_px = np.c_[rng.uniform(x0, x1, 30), rng.uniform(y0, y1, 30)]
    Ki = np.linalg.inv(K)

    def dirs(px: NDArray[np.float64]) -> NDArray[np.float64]:
        return (np.c_[px, np.ones(px.shape[0])] @ Ki.T) @ T[0, :3, :3].T

    bg_d, obj_d = dirs(bg_px), dirs(obj_px)
    xy_all, in_all, mov_all, offsets = [], [], [], [0]
    for i in range(n):
        bg = project(T[i], bg_d)
        ob = project(T[i], obj_d)
        moving = onset is not None and i >= onset
        if moving:
            ob = ob + rng.normal(0, 0.5, ob.shape) + 3.0 * (i - onset + 1)
        xy = np.vstack([bg, ob])
        inl = np.r_[rng.random(bg.shape[0]) > bg_outlier_rate,
                    np.full(ob.shape[0], not moving)]
        mov = np.r_[np.zeros(bg.shape[0], bool), np.full(ob.shape[0], moving)]
        keep = (xy[:, 0] >= 0) & (xy[:, 0] < W) & (xy[:, 1] >= 0) & (xy[:, 1] < H)
        xy_all.append(xy[keep].astype(np.float32))
        in_all.append(inl[keep])
        mov_all.append(mov[keep])
        offsets.append(offsets[-1] + int(keep.sum()))
    hv = Harvest(frame_index=np.arange(n), t_ns=np.arange(n) * 50_000_000,
                 map_id=np.zeros(n, np.int64), T_world_cam=T,
                 offsets=np.asarray(offsets, np.int64), xy=np.concatenate(xy_all),
                 inlier=np.concatenate(in_all), K=K, width=W, height=H, runs=1, min_runs=1)
    return hv, np.concatenate(mov_all)


def textured(h: int, w: int, seed: int, cell: int) -> NDArray[np.uint8]:
    """A blocky random texture (what ORB and flow can lock on to)."""
    rng = np.random.default_rng(seed)
    import cv2

    small = rng.integers(30, 226, (h // cell + 2, w // cell + 2)).astype(np.uint8)
    big = cv2.resize(small, (small.shape[1] * cell, small.shape[0] * cell),
                     interpolation=cv2.INTER_NEAREST)
    return np.ascontiguousarray(big[:h, :w])


def moving_square_video(n: int = 24, onset: int = 12, size: int = 60, speed: float = 2.5,
                        seed: int = 0) -> tuple[list[NDArray[np.uint8]], list[NDArray[np.bool_]]]:
    """A static camera over a textured background; a differently textured square, still until
    ``onset``, then moving right ``speed`` px per frame. Frames and true masks."""
    bg = textured(H, W, seed, 12)
    obj = textured(size, size, seed + 1, 5)
    frames, masks = [], []
    for i in range(n):
        x = 300 + (speed * (i - onset) if i > onset else 0.0)
        xi = round(x)
        im = bg.copy()
        im[150:150 + size, xi:xi + size] = obj
        m = np.zeros((H, W), bool)
        m[150:150 + size, xi:xi + size] = True
        rng = np.random.default_rng(seed + 100 + i)
        noisy = np.clip(im.astype(np.float32) + rng.normal(0, 1.0, im.shape), 0, 255)
        frames.append(noisy.astype(np.uint8))
        masks.append(m)
    return frames, masks
