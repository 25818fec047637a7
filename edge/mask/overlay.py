"""``--overlay DIR``: every N-th frame as a picture a person can check the mask on.

``DIR/<index:06d>_<t_ns>.png`` is the rectified left image in grey with:

* the dynamic mask tinted red (the pixels whose keypoints are dropped);
* the keypoints the SLAM kept: green where tracking found them an inlier, yellow an outlier,
  blue when they matched no map point;
* the keypoints the mask dropped, as magenta crosses: corners that an unmasked extractor (the same
  ORB settings, run again on this image for the picture only) picks on masked pixels;
* a caption: frame index, mask id, kept / dropped counts.

Files are written to a temporary name and renamed, so an interrupted run leaves whole PNGs.
"""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np

from edge.errors import InputError
from edge.features.orb import OrbConfig, OrbExtractor
from edge.mask.filter import dynamic_at
from edge.mask.writer import write_png_atomic
from edge.slam.frame import Frame
from edge.types import BoolMask, GrayImage

log = logging.getLogger(__name__)

_RED = (40, 40, 230)
_GREEN = (60, 200, 60)
_YELLOW = (0, 220, 240)
_BLUE = (230, 140, 40)
_MAGENTA = (255, 80, 255)


class OverlayWriter:
    """Writes an overlay PNG for every ``every``-th frame (frame indices 0, N, 2N, ...).

    Args:
        folder: created if needed.
        every: frame interval (>= 1).
        model_id: the mask's id, written in the caption.
        orb: the extractor settings the runtime uses (to show the dropped keypoints).

    Raises:
        InputError: the folder cannot be created, ``every`` < 1, or a file cannot be written.
    """

    def __init__(self, folder: str | Path, every: int = 10, model_id: str = "none",
                 orb: OrbConfig | None = None) -> None:
        if every < 1:
            raise InputError(None, f"--overlay-every must be at least 1, got {every}")
        self.folder = Path(folder)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(self.folder, f"cannot create the overlay folder: {e.strerror}") from e
        self.every = every
        self.model_id = model_id
        self._orb = OrbExtractor(orb)
        self.written = 0

    def write(self, index: int, t_ns: int, left: GrayImage, mask: BoolMask | None,
              frame: Frame) -> Path | None:
        """Draw and write frame ``index`` if it is one of every N; the file written, or None."""
        if index % self.every:
            return None
        img = self.render(left, mask, frame, index)
        final = self.folder / f"{index:06d}_{t_ns}.png"
        write_png_atomic(final, img, "overlay")
        self.written += 1
        return final

    def render(self, left: GrayImage, mask: BoolMask | None, frame: Frame,
               index: int) -> np.ndarray:
        """The overlay image, BGR uint8 ``(h, w, 3)``."""
        img = cv2.cvtColor(left, cv2.COLOR_GRAY2BGR)
        n_dropped = 0
        if mask is not None and mask.any():
            tint = img.copy()
            tint[mask] = (0.45 * tint[mask] + 0.55 * np.array(_RED)).astype(np.uint8)
            img = tint
            contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                           cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(img, contours, -1, _RED, 1, cv2.LINE_AA)
            unmasked, _ = self._orb.extract(left)
            on_mask = unmasked.xy[dynamic_at(unmasked.xy, mask)]
            n_dropped = int(on_mask.shape[0])
            for x, y in np.rint(on_mask).astype(int):
                cv2.drawMarker(img, (int(x), int(y)), _MAGENTA, cv2.MARKER_TILTED_CROSS, 7, 1)
        xy = np.rint(frame.keypoints.xy).astype(int)
        matched = frame.point_rows >= 0
        for i, (x, y) in enumerate(xy):
            colour = _BLUE if not matched[i] else (_YELLOW if frame.outlier[i] else _GREEN)
            cv2.circle(img, (int(x), int(y)), 3, colour, 1, cv2.LINE_AA)
        caption = (f"frame {index}  mask {self.model_id}  kept {len(frame)} "
                   f"(inliers {int((matched & ~frame.outlier).sum())})  dropped {n_dropped}")
        cv2.rectangle(img, (0, 0), (img.shape[1], 22), (0, 0, 0), -1)
        cv2.putText(img, caption, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                    cv2.LINE_AA)
        return img
