"""Keyframes: frames kept in the map, with their keypoints, pose and map point references."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from edge.features.types import INV_LEVEL_SIGMA2, Keypoints
from edge.slam.frame import Frame
from edge.transforms import invert_T
from edge.types import RectifiedCamera

F64 = NDArray[np.float64]


@dataclass
class KeyFrame:
    """A keyframe of the map.

    Attributes:
        id: unique within the process, increasing with insertion time.
        frame_index, t_ns: the input frame it was made from.
        keypoints, u_right, depth_m: as in :class:`~edge.slam.frame.Frame` (``(n,)`` each).
        T_cam_world: 4x4 pose, refined by local bundle adjustment (under the map lock).
        point_rows: ``(n,)`` int64 map point row per keypoint, ``-1`` for none.
        covisible: ``{keyframe id: number of shared map points}`` (at least 15, or the best one).
    """

    id: int
    frame_index: int
    t_ns: int
    keypoints: Keypoints
    u_right: F64
    depth_m: F64
    camera: RectifiedCamera
    T_cam_world: F64
    point_rows: NDArray[np.int64]
    covisible: dict[int, int] = field(default_factory=dict)
    bad: bool = False

    @staticmethod
    def from_frame(kf_id: int, frame: Frame) -> KeyFrame:
        """A keyframe holding a copy of a tracked frame's data (the frame must have a pose)."""
        if frame.T_cam_world is None:
            raise ValueError("a keyframe needs a tracked frame")
        rows = frame.point_rows.copy()
        rows[frame.outlier] = -1
        return KeyFrame(
            id=kf_id,
            frame_index=frame.index,
            t_ns=frame.t_ns,
            keypoints=frame.keypoints,
            u_right=frame.u_right,
            depth_m=frame.depth_m,
            camera=frame.camera,
            T_cam_world=frame.T_cam_world.copy(),
            point_rows=rows,
        )

    def __len__(self) -> int:
        return len(self.keypoints)

    @property
    def T_world_cam(self) -> F64:
        return invert_T(self.T_cam_world)

    @property
    def center(self) -> F64:
        """Camera centre in the world, ``(3,)``."""
        R, t = self.T_cam_world[:3, :3], self.T_cam_world[:3, 3]
        return -R.T @ t

    @property
    def uv(self) -> F64:
        return self.keypoints.xy.astype(np.float64)

    @property
    def inv_sigma2(self) -> F64:
        return INV_LEVEL_SIGMA2[self.keypoints.octave]

    def best_covisible(self, n: int) -> list[int]:
        """Ids of the ``n`` keyframes sharing the most points with this one, best first."""
        items = sorted(self.covisible.items(), key=lambda kv: -kv[1])
        return [k for k, _ in items[:n]]
