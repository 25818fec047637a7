"""Image pyramid with exact level-to-full-resolution coordinate mapping.

Level ``0`` is the input image; level ``i`` is level ``i-1`` resized by ``1 / SCALE_FACTOR`` with
bilinear interpolation (``cv2.resize``), its size rounded to whole pixels. Because
``cv2.resize`` aligns pixel *centres*, a pixel ``x_l`` of level ``l`` sits at
``(x_l + 0.5) * sx[l] - 0.5`` in level 0, with ``sx[l] = width_0 / width_l`` (the product of the
per-step ratios telescopes). Using that mapping instead of the nominal ``x_l * 1.2 ** l``
removes a bias of up to 1.3 px on the coarsest level.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.features.types import N_LEVELS, SCALE_FACTOR
from edge.types import GrayImage


@dataclass(frozen=True)
class ImagePyramid:
    """The levels of one image and their exact scales.

    Attributes:
        levels: ``N_LEVELS`` uint8 images, ``levels[0]`` is the input, shape ``(h_l, w_l)``.
        scale_x: ``(n_levels,)`` float64, ``width_0 / width_l``.
        scale_y: ``(n_levels,)`` float64, ``height_0 / height_l``.
    """

    levels: tuple[GrayImage, ...]
    scale_x: NDArray[np.float64]
    scale_y: NDArray[np.float64]

    def to_level0(
        self, xy: NDArray[np.float32], level: int
    ) -> NDArray[np.float32]:
        """Map ``(n, 2)`` pixel coordinates of ``level`` into level 0 (float32)."""
        out = np.empty_like(xy, dtype=np.float32)
        out[:, 0] = (xy[:, 0] + 0.5) * self.scale_x[level] - 0.5
        out[:, 1] = (xy[:, 1] + 0.5) * self.scale_y[level] - 0.5
        return out

    def to_level(
        self, xy0: NDArray[np.float32], level: NDArray[np.int32]
    ) -> NDArray[np.float64]:
        """Map ``(n, 2)`` level-0 coordinates into each point's own ``level`` ``(n,)`` (float64)."""
        out = np.empty(xy0.shape, dtype=np.float64)
        out[:, 0] = (xy0[:, 0] + 0.5) / self.scale_x[level] - 0.5
        out[:, 1] = (xy0[:, 1] + 0.5) / self.scale_y[level] - 0.5
        return out


def build_pyramid(
    image: GrayImage, n_levels: int = N_LEVELS, scale_factor: float = SCALE_FACTOR
) -> ImagePyramid:
    """Build the pyramid of ``image`` (uint8, ``(h, w)``).

    Level ``l`` has size ``round(w / scale_factor**l) x round(h / scale_factor**l)``.
    """
    if image.ndim != 2 or image.dtype != np.uint8:
        raise ValueError(f"build_pyramid needs a 2-D uint8 image, got {image.dtype} {image.shape}")
    h0, w0 = image.shape
    levels: list[GrayImage] = [np.ascontiguousarray(image)]
    for lvl in range(1, n_levels):
        s = scale_factor**lvl
        size = (max(1, round(w0 / s)), max(1, round(h0 / s)))
        levels.append(
            np.asarray(cv2.resize(levels[-1], size, interpolation=cv2.INTER_LINEAR), np.uint8)
        )
    scale_x = np.array([w0 / lv.shape[1] for lv in levels], dtype=np.float64)
    scale_y = np.array([h0 / lv.shape[0] for lv in levels], dtype=np.float64)
    return ImagePyramid(levels=tuple(levels), scale_x=scale_x, scale_y=scale_y)
