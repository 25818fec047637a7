"""``--save-masks DIR``: write the mask used for each frame as ``DIR/<t_ns>.png`` (0 / 255).

The timestamp is zero-padded to 19 digits (:func:`mask_file_name`), so the names sort in time
order in a file browser and with ``ls``; ``--mask DIR`` reads padded and unpadded names alike.

Each file is written to a temporary name in the same folder and renamed into place, so an
interrupted run never leaves a torn PNG; the folder is then directly usable as ``--mask DIR``.
A frame processed without a mask (``--mask none``) gets an all-zero mask.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import cv2
import numpy as np

from edge.errors import InputError
from edge.output_paths import check_output_dir
from edge.types import BoolMask

log = logging.getLogger(__name__)


#: Digits of a zero-padded nanosecond timestamp (int64 holds at most 19).
NAME_DIGITS = 19


def mask_file_name(t_ns: int) -> str:
    """``0001403636579763555584.png``-style name: ``t_ns`` zero-padded to 19 digits."""
    return f"{int(t_ns):0{NAME_DIGITS}d}.png"



def write_png_atomic(final: Path, image: np.ndarray, what: str) -> None:
    """Encode ``image`` as PNG and write it to ``final`` by a temporary file and a rename, so a
    reader never sees half a file; one :class:`InputError` naming the file when it cannot."""
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise InputError(final, f"could not encode the {what}")
    tmp = final.with_name(f".{final.name}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data.tobytes())
        os.replace(tmp, final)
    except OSError as e:
        raise InputError(final, f"cannot write the {what}: {e.strerror}") from e

class MaskWriter:
    """Writes ``<t_ns>.png`` masks (zero-padded names) into ``folder`` (created if needed).

    Raises:
        InputError: (at construction, before any frame) the folder is a file or cannot be
            created or written; (on write) a file cannot be written.
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = check_output_dir(folder, "--save-masks")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(self.folder, f"cannot create the mask folder: {e.strerror}") from e
        if not os.access(self.folder, os.W_OK | os.X_OK):
            raise InputError(self.folder, "--save-masks: the folder is not writable")
        self.written = 0

    def write(self, t_ns: int, mask: BoolMask | None, shape: tuple[int, int]) -> Path:
        """Write the mask of frame ``t_ns``; ``None`` writes zeros of ``shape`` ``(h, w)``."""
        if mask is None:
            img = np.zeros(shape, dtype=np.uint8)
        else:
            if mask.shape != tuple(shape):
                raise ValueError(f"mask {mask.shape} does not match the image {shape}")
            img = np.where(mask, np.uint8(255), np.uint8(0))
        final = self.folder / mask_file_name(t_ns)
        write_png_atomic(final, img, "mask")
        self.written += 1
        return final
