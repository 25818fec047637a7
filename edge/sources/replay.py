"""``open_replay(path)``: the right reader for a recorded folder.

* ``DIR/recording.yaml`` → a native recording (:class:`~edge.sources.recording.RecordingReader`);
* ``DIR/mav0/cam0/data.csv`` or ``DIR/cam0/data.csv`` → EuRoC ASL
  (:class:`~edge.sources.euroc.EurocReader`).

Both readers are ``StereoSource`` s with random access (``len``, ``reader[i]``).
"""

from __future__ import annotations

from pathlib import Path

from edge.errors import RecordingError
from edge.sources.euroc import EurocReader, find_mav0
from edge.sources.recording import RecordingReader

ReplaySource = RecordingReader | EurocReader


def replay_kind(path: str | Path) -> str:
    """``"native"`` or ``"euroc"``; raises :class:`RecordingError` when it is neither."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(path, "no such folder")
    if not path.is_dir():
        raise RecordingError(path, "not a folder (a recording is a folder)")
    if (path / "recording.yaml").is_file():
        return "native"
    if find_mav0(path) is not None:
        return "euroc"
    raise RecordingError(path, "neither a native recording (no recording.yaml) nor a EuRoC "
                         "folder (no mav0/cam0/data.csv)")


def open_replay(path: str | Path, *, masks: bool = True) -> ReplaySource:
    """Open the recorded folder ``path`` with the reader its contents call for; ``masks``
    False leaves its ground-truth masks unread (frames' ``gt_mask`` None)."""
    if replay_kind(path) == "native":
        return RecordingReader(path, masks=masks)
    return EurocReader(path, masks=masks)
