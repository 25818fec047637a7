"""``--mask gt``: the ground-truth dynamic masks a recording carries (``StereoFrame.gt_mask``)."""

from __future__ import annotations

from pathlib import Path

from edge.errors import RecordingError
from edge.types import BoolMask, StereoFrame


class GroundTruthMask:
    """Returns each frame's ground-truth mask; a frame without one is an error.

    Args:
        recording: the recording the frames come from, named in error messages.
    """

    def __init__(self, recording: str | Path | None = None) -> None:
        self.recording = None if recording is None else Path(recording)

    def mask_for(self, frame: StereoFrame) -> BoolMask | None:
        """``frame.gt_mask`` (bool ``(h, w)``).

        Raises:
            RecordingError: the frame has no ground-truth mask (the recording has no
                ``masks.bin``), or the mask's size differs from the image's.
        """
        mask = frame.gt_mask
        if mask is None:
            raise RecordingError(
                self.recording,
                f"--mask gt: frame {frame.index} (t_ns {frame.t_ns}) has no ground-truth mask "
                "(the recording carries no masks); use --mask none or --mask DIR",
            )
        if mask.shape != frame.left.shape:
            raise RecordingError(
                self.recording,
                f"ground-truth mask of frame t_ns {frame.t_ns} is {mask.shape[1]}x{mask.shape[0]}"
                f", the image is {frame.left.shape[1]}x{frame.left.shape[0]}",
            )
        return mask
