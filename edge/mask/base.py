"""Where the dynamic-pixel mask of a frame comes from: the ``MaskProvider`` protocol.

A provider returns, for each frame, a bool mask of the *left* image (True = dynamic pixel, shape
``(height, width)`` of the frame) or ``None`` when it has nothing to say. Keypoints on dynamic
pixels are removed right after detection, before stereo matching.

Providers: :class:`NullMask` (``--mask none``), :class:`edge.mask.gt.GroundTruthMask`
(``--mask gt``), :class:`edge.mask.folder.FolderMask` (``--mask DIR``); the ONNX network comes later
behind the same protocol.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from edge.types import BoolMask, StereoFrame


@runtime_checkable
class MaskProvider(Protocol):
    """Gives the dynamic mask of a frame's left image."""

    def mask_for(self, frame: StereoFrame) -> BoolMask | None:
        """Bool ``(h, w)`` mask of ``frame.left`` (True = dynamic), or ``None`` for no mask."""
        ...


class NullMask:
    """No mask: every pixel is static (``--mask none``)."""

    def mask_for(self, frame: StereoFrame) -> BoolMask | None:
        """Always ``None``."""
        return None
