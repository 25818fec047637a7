"""Data classes for image features and the pyramid constants shared by extractor and optimiser.

Conventions:

* Keypoint coordinates are always in the full-resolution (level-0) image: ``x`` right, ``y`` down,
  pixels, ``float32``. A keypoint detected on level ``o`` has scale ``SCALE_FACTOR ** o``; its
  detection uncertainty grows with that scale, so the optimiser weights its reprojection error by
  ``INV_LEVEL_SIGMA2[o]``.
* Descriptors are ORB's 256-bit rBRIEF strings packed as 32 bytes (``uint8``), one row per keypoint.
* ``StereoKeypoints`` holds the left keypoints and, per keypoint, where it was matched in the right
  (rectified) image; unmatched keypoints carry NaN in ``u_right`` and ``depth_m``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: Ratio between two successive pyramid levels (ORB-SLAM2: 1.2).
SCALE_FACTOR: float = 1.2
#: Number of pyramid levels (ORB-SLAM2: 8).
N_LEVELS: int = 8
#: ``LEVEL_SCALE[o] = SCALE_FACTOR ** o``, shape ``(N_LEVELS,)``, float64.
LEVEL_SCALE: NDArray[np.float64] = SCALE_FACTOR ** np.arange(N_LEVELS, dtype=np.float64)
#: ``1 / LEVEL_SCALE``.
INV_LEVEL_SCALE: NDArray[np.float64] = 1.0 / LEVEL_SCALE
#: Variance (pixels²) of a keypoint position on each level: ``LEVEL_SCALE ** 2``.
LEVEL_SIGMA2: NDArray[np.float64] = LEVEL_SCALE**2
#: Information weight per level: ``1 / LEVEL_SIGMA2``.
INV_LEVEL_SIGMA2: NDArray[np.float64] = 1.0 / LEVEL_SIGMA2
#: Length of one descriptor in bytes (256 bits).
DESCRIPTOR_BYTES: int = 32

for _arr in (LEVEL_SCALE, INV_LEVEL_SCALE, LEVEL_SIGMA2, INV_LEVEL_SIGMA2):
    _arr.setflags(write=False)


@dataclass(frozen=True)
class Keypoints:
    """``n`` keypoints of one image, coordinates in the full-resolution (level 0) image.

    Attributes:
        xy: ``(n, 2)`` float32, ``x`` right, ``y`` down, pixels.
        octave: ``(n,)`` int32, pyramid level; scale ``= SCALE_FACTOR ** octave``.
        angle: ``(n,)`` float32, orientation in degrees ``[0, 360)`` (intensity centroid).
        response: ``(n,)`` float32, FAST corner score (higher = stronger).
        descriptors: ``(n, 32)`` uint8, ORB 256-bit rBRIEF descriptors.
    """

    xy: NDArray[np.float32]
    octave: NDArray[np.int32]
    angle: NDArray[np.float32]
    response: NDArray[np.float32]
    descriptors: NDArray[np.uint8]

    def __post_init__(self) -> None:
        n = self.xy.shape[0]
        if self.xy.shape != (n, 2):
            raise ValueError(f"Keypoints.xy must be (n, 2), got {self.xy.shape}")
        for name in ("octave", "angle", "response"):
            if getattr(self, name).shape != (n,):
                shape = getattr(self, name).shape
                raise ValueError(f"Keypoints.{name} must be ({n},), got {shape}")
        if self.descriptors.shape != (n, DESCRIPTOR_BYTES):
            raise ValueError(
                f"Keypoints.descriptors must be ({n}, {DESCRIPTOR_BYTES}), "
                f"got {self.descriptors.shape}"
            )

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    @staticmethod
    def empty() -> Keypoints:
        """Zero keypoints, with the right shapes and dtypes."""
        return Keypoints(
            xy=np.zeros((0, 2), np.float32),
            octave=np.zeros(0, np.int32),
            angle=np.zeros(0, np.float32),
            response=np.zeros(0, np.float32),
            descriptors=np.zeros((0, DESCRIPTOR_BYTES), np.uint8),
        )

    def subset(self, index: NDArray[np.bool_] | NDArray[np.intp]) -> Keypoints:
        """The keypoints selected by a boolean mask ``(n,)`` or an integer index array."""
        return Keypoints(
            xy=self.xy[index],
            octave=self.octave[index],
            angle=self.angle[index],
            response=self.response[index],
            descriptors=self.descriptors[index],
        )


@dataclass(frozen=True)
class StereoKeypoints:
    """Left keypoints and their stereo match in the rectified right image.

    Attributes:
        left: the ``n`` left keypoints.
        u_right: ``(n,)`` float32, sub-pixel ``x`` of the match in the right image (same row as
            the left keypoint, since the pair is rectified); NaN where unmatched.
        depth_m: ``(n,)`` float32, ``fx * baseline / (x_left - u_right)``, metres; NaN where
            unmatched.
    """

    left: Keypoints
    u_right: NDArray[np.float32]
    depth_m: NDArray[np.float32]

    def __post_init__(self) -> None:
        n = len(self.left)
        if self.u_right.shape != (n,) or self.depth_m.shape != (n,):
            raise ValueError(
                f"StereoKeypoints: u_right {self.u_right.shape} and depth_m {self.depth_m.shape} "
                f"must both be ({n},)"
            )

    def __len__(self) -> int:
        return len(self.left)

    @property
    def matched(self) -> NDArray[np.bool_]:
        """``(n,)`` bool, True where the keypoint has a stereo match (finite depth)."""
        return np.isfinite(self.depth_m)
