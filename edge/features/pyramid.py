"""Image pyramid with exact level-to-full-resolution coordinate mapping.

Level ``0`` is the input image; level ``i`` is level ``i-1`` resized by ``1 / SCALE_FACTOR`` with
bilinear interpolation (``cv2.resize``), its size rounded to whole pixels. Because
``cv2.resize`` aligns pixel *centres*, a pixel ``x_l`` of level ``l`` sits at
``(x_l + 0.5) * sx[l] - 0.5`` in level 0, with ``sx[l] = width_0 / width_l`` (the product of the
per-step ratios telescopes). Using that mapping instead of the nominal ``x_l * 1.2 ** l``
removes a bias of up to 1.3 px on the coarsest level.

All levels live in ONE contiguous uint8 buffer (``flat``), level ``l`` at ``offsets[l]``, row-major
with its own width: ``levels[l]`` are views of it. Code that reads windows from many levels at once
(stereo refinement) gathers from ``flat`` with one index computation instead of a loop over levels.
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
        flat: ``(sum of h_l * w_l,)`` uint8, the buffer the levels are views of.
        offsets: ``(n_levels,)`` int64, index in ``flat`` of pixel ``(0, 0)`` of each level.
        widths: ``(n_levels,)`` int64, ``w_l`` (the row stride of level ``l`` in ``flat``).
    """

    levels: tuple[GrayImage, ...]
    scale_x: NDArray[np.float64]
    scale_y: NDArray[np.float64]
    flat: NDArray[np.uint8]
    offsets: NDArray[np.int64]
    widths: NDArray[np.int64]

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
    sizes = [(w0, h0)]
    for lvl in range(1, n_levels):
        s = scale_factor**lvl
        sizes.append((max(1, round(w0 / s)), max(1, round(h0 / s))))
    areas = np.array([w * h for w, h in sizes], dtype=np.int64)
    offsets = np.concatenate(([0], np.cumsum(areas)[:-1])).astype(np.int64)
    flat = np.empty(int(areas.sum()), dtype=np.uint8)
    views = [
        flat[o : o + a].reshape(h, w)
        for o, a, (w, h) in zip(offsets.tolist(), areas.tolist(), sizes, strict=True)
    ]
    views[0][...] = image
    for lvl in range(1, n_levels):
        # Written straight into the buffer: cv2.resize fills a matching contiguous ``dst``.
        out = cv2.resize(views[lvl - 1], sizes[lvl], dst=views[lvl],
                         interpolation=cv2.INTER_LINEAR)
        if out is not views[lvl]:  # a binding that allocated anyway: copy into place
            views[lvl][...] = out
    scale_x = np.array([w0 / w for w, _ in sizes], dtype=np.float64)
    scale_y = np.array([h0 / h for _, h in sizes], dtype=np.float64)
    widths = np.array([w for w, _ in sizes], dtype=np.int64)
    return ImagePyramid(levels=tuple(views), scale_x=scale_x, scale_y=scale_y, flat=flat,
                        offsets=offsets, widths=widths)
