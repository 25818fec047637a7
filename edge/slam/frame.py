"""The frame the tracker works on: keypoints with stereo depth, matched map points, a pose."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from edge.features.types import INV_LEVEL_SIGMA2, Keypoints, StereoKeypoints
from edge.slam.matching import KeypointGrid
from edge.transforms import invert_T
from edge.types import RectifiedCamera

F64 = NDArray[np.float64]


@dataclass
class Frame:
    """One input frame after feature extraction, mutated by tracking.

    Attributes:
        index, t_ns: position in the input stream and timestamp (ns) of the input frame.
        keypoints: the ``n`` left keypoints (full-resolution pixels).
        u_right: ``(n,)`` float64 right-image ``x`` of the stereo match; NaN where none (and
            everywhere in monocular mode).
        depth_m: ``(n,)`` float64 stereo depth, NaN where none.
        camera: the rectified camera the pixels live in.
        point_rows: ``(n,)`` int64, the map point row (see ``MapPoints``) matched to each
            keypoint, ``-1`` for none.
        outlier: ``(n,)`` bool, True where the match was rejected by the last pose optimisation.
        point_uids: ``(n,)`` int64 unique id of the matched point (``-1`` for none), fixed when
            tracking of the frame ends (rows can be reused later, uids never).
        T_cam_world: the tracked pose, ``None`` until (and unless) tracking succeeds.
    """

    index: int
    t_ns: int
    keypoints: Keypoints
    u_right: F64
    depth_m: F64
    camera: RectifiedCamera
    point_rows: NDArray[np.int64] = field(init=False)
    outlier: NDArray[np.bool_] = field(init=False)
    point_uids: NDArray[np.int64] = field(init=False)
    T_cam_world: F64 | None = None
    _grid: KeypointGrid | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        n = len(self.keypoints)
        self.u_right = np.asarray(self.u_right, dtype=np.float64).reshape(n)
        self.depth_m = np.asarray(self.depth_m, dtype=np.float64).reshape(n)
        self.point_rows = np.full(n, -1, dtype=np.int64)
        self.outlier = np.zeros(n, dtype=bool)
        self.point_uids = np.full(n, -1, dtype=np.int64)

    def grid(self) -> KeypointGrid:
        """The keypoint grid for projection searches (built on first use)."""
        if self._grid is None:
            self._grid = KeypointGrid(self.uv, self.camera.width, self.camera.height)
        return self._grid

    @staticmethod
    def from_stereo(
        index: int, t_ns: int, stereo: StereoKeypoints, camera: RectifiedCamera
    ) -> Frame:
        """A stereo frame from matched stereo keypoints."""
        return Frame(index, t_ns, stereo.left, stereo.u_right.astype(np.float64),
                     stereo.depth_m.astype(np.float64), camera)

    @staticmethod
    def from_mono(index: int, t_ns: int, keypoints: Keypoints, camera: RectifiedCamera) -> Frame:
        """A monocular frame: no stereo match for any keypoint."""
        n = len(keypoints)
        return Frame(index, t_ns, keypoints, np.full(n, np.nan), np.full(n, np.nan), camera)

    def __len__(self) -> int:
        return len(self.keypoints)

    @property
    def uv(self) -> F64:
        """``(n, 2)`` float64 keypoint pixels."""
        return self.keypoints.xy.astype(np.float64)

    @property
    def inv_sigma2(self) -> F64:
        """``(n,)`` information weight of each keypoint's pyramid level."""
        return INV_LEVEL_SIGMA2[self.keypoints.octave]

    @property
    def T_world_cam(self) -> F64 | None:
        return None if self.T_cam_world is None else invert_T(self.T_cam_world)

    def matched(self) -> NDArray[np.intp]:
        """Indices of keypoints with a map point (inliers and outliers)."""
        return np.flatnonzero(self.point_rows >= 0)

    def inliers(self) -> NDArray[np.intp]:
        """Indices of keypoints with a map point that the last optimisation accepted."""
        return np.flatnonzero((self.point_rows >= 0) & ~self.outlier)
