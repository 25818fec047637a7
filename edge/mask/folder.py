"""``--mask DIR``: a folder of PNG masks named ``<t_ns>.png`` (non-zero pixel = dynamic).

Each mask has the size of the left image; 8- or 16-bit, grey or colour (any non-zero channel
counts as dynamic). Files whose names are not ``<digits>.png`` are ignored; the digits may be
zero-padded (``--save-masks`` writes 19 digits so names sort in time order).

A frame whose mask file is missing is an **error** by default: a silently empty mask would let
dynamic objects into the map and look like a SLAM failure. Pass ``allow_missing=True`` to treat a
missing mask as "nothing dynamic" instead (the count of such frames is logged at the end, see
:meth:`FolderMask.missing_count`).
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

import cv2
import numpy as np

from edge.errors import InputError
from edge.types import BoolMask, StereoFrame

log = logging.getLogger(__name__)

_NAME = re.compile(r"^(\d+)\.png$")


class FolderMask:
    """Reads the mask of each frame from ``folder/<t_ns>.png``.

    Raises:
        InputError: (at construction) the folder is missing, not a folder, or holds no
            ``<t_ns>.png`` file.
    """

    def __init__(self, folder: str | Path, allow_missing: bool = False) -> None:
        self.folder = Path(folder)
        self.allow_missing = allow_missing
        if not self.folder.exists():
            raise InputError(self.folder, "mask folder does not exist")
        if not self.folder.is_dir():
            raise InputError(self.folder, "is not a folder (--mask takes none, gt or a folder)")
        self._files: dict[int, Path] = {}
        for p in self.folder.iterdir():
            m = _NAME.match(p.name)
            if m and p.is_file():
                self._files[int(m.group(1))] = p
        if not self._files:
            raise InputError(self.folder, "holds no mask named <timestamp_ns>.png")
        self._missing = 0
        log.info("mask folder %s: %d masks", self.folder, len(self._files))

    @property
    def missing_count(self) -> int:
        """Frames so far for which no mask file existed (only with ``allow_missing``)."""
        return self._missing

    def mask_for(self, frame: StereoFrame) -> BoolMask | None:
        """The mask of ``frame`` (bool, same shape as ``frame.left``).

        Raises:
            InputError: no file for ``frame.t_ns`` (unless ``allow_missing``), the file is not a
                readable image, or its size differs from the frame's.
        """
        path = self._files.get(frame.t_ns)
        if path is None:
            if not self.allow_missing:
                raise InputError(
                    self.folder / f"{frame.t_ns}.png",
                    f"no mask for frame {frame.index} (every frame needs one)",
                )
            self._missing += 1
            if self._missing == 1:
                log.warning("%s: no mask for t_ns %d, treated as empty", self.folder, frame.t_ns)
            return None
        return read_mask(path, frame.left.shape)


def read_mask(path: Path, shape: tuple[int, ...]) -> BoolMask:
    """Read one mask PNG as bool ``shape`` (True where any channel is non-zero).

    Raises:
        InputError: the file is unreadable or not of size ``shape``.
    """
    data = np.fromfile(path, dtype=np.uint8) if path.is_file() else None
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data is not None and data.size else None
    if img is None:
        raise InputError(path, "is not a readable PNG image")
    if img.shape[:2] != tuple(shape[:2]):
        raise InputError(
            path, f"mask is {img.shape[1]}x{img.shape[0]}, the image is {shape[1]}x{shape[0]}"
        )
    mask = img != 0
    if mask.ndim == 3:
        mask = mask.any(axis=2)
    return np.ascontiguousarray(mask)
