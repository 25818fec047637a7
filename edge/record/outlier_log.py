"""``--outlier-log FILE``: every SLAM match of every frame with its inlier/outlier label.

This is what the offline trainer learns from. The file is binary, little-endian, streamed one
frame record at a time (each written with a single ``write`` and flushed), so an interrupted run
leaves a file whose complete records all read back; the reader drops a torn last record with a
warning.

Layout, version 1::

    file header
      magic        8 bytes   b"EDGEOLOG"
      version      uint32    1
      meta_len     uint32    length of the JSON that follows
      meta         meta_len bytes of UTF-8 JSON: {"camera": {"width", "height", "fx", "fy",
                   "cx", "cy", "baseline_m"}, "mono": bool, "source": str}
    frame record (repeated)
      magic        4 bytes   b"FRM1"
      n            uint32    number of match entries
      t_ns         int64     timestamp of the input frame
      frame_index  int64     position in the input stream
      map_id       int32     which map (increments when a new map is started)
      state        uint8     0 initializing, 1 ok (tracked), 2 lost
      pad          3 bytes
      n_keypoints  uint32    keypoints detected in the (masked) left image
      pad          4 bytes
      T_world_cam  12 float64  rows 0..2 of the 4x4 pose, row-major; NaN when not tracked
      entries      n x 20 bytes, one per keypoint matched to a map point:
                     x float32, y float32   keypoint pixel in the rectified left image
                     point_id int64         unique map point id (never reused in a run)
                     octave uint8           pyramid level of the keypoint
                     inlier uint8           1 = inlier after the final pose optimisation
                     stereo uint8           1 = the keypoint had a stereo match
                     pad uint8
      crc32        uint32    zlib.crc32 of the record from its magic to the last entry

Entries exist only for frames that were tracked (state 1) or whose tracking attempt produced
matches; a lost frame is recorded with its state and usually no entries. A frame whose image
carried no information (black, saturated or frozen, see ``edge/image_check.py``) has
``n_keypoints`` 0, no entries and a NaN pose; a frozen one keeps the tracker's state (it can be
1, ok, without a pose).
"""

from __future__ import annotations

import json
import logging
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from edge.errors import InputError

log = logging.getLogger(__name__)

MAGIC = b"EDGEOLOG"
VERSION = 1
RECORD_MAGIC = b"FRM1"
_FILE_HEAD = struct.Struct("<8sII")
_REC_HEAD = struct.Struct("<4sIqqiB3xI4x12d")
_CRC = struct.Struct("<I")

#: One match entry (20 bytes, packed).
ENTRY_DTYPE = np.dtype(
    [("x", "<f4"), ("y", "<f4"), ("point_id", "<i8"), ("octave", "u1"), ("inlier", "u1"),
     ("stereo", "u1"), ("pad", "u1")]
)
assert ENTRY_DTYPE.itemsize == 20

STATE_CODES = {"initializing": 0, "ok": 1, "lost": 2}
STATE_NAMES = {v: k for k, v in STATE_CODES.items()}


class OutlierLogError(InputError):
    """An outlier log cannot be written, or is not one / is damaged when read."""


@dataclass(frozen=True)
class OutlierLogFrame:
    """One frame record; ``entries`` is a structured array of :data:`ENTRY_DTYPE`."""

    t_ns: int
    frame_index: int
    map_id: int
    state: str
    n_keypoints: int
    T_world_cam: NDArray[np.float64] | None
    entries: NDArray[Any]

    @property
    def xy(self) -> NDArray[np.float32]:
        """``(n, 2)`` keypoint pixels."""
        return np.stack([self.entries["x"], self.entries["y"]], axis=1)

    @property
    def point_id(self) -> NDArray[np.int64]:
        return self.entries["point_id"].astype(np.int64)

    @property
    def inlier(self) -> NDArray[np.bool_]:
        return self.entries["inlier"].astype(bool)


class OutlierLogWriter:
    """Streams frame records to ``path`` (truncates it); use as a context manager."""

    def __init__(self, path: str | Path, meta: dict[str, Any]) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh: IO[bytes] | None = self.path.open("wb")
        except OSError as e:
            raise OutlierLogError(self.path, f"cannot write the outlier log: {e.strerror}") from e
        blob = json.dumps(meta, sort_keys=True).encode("utf-8")
        self._fh.write(_FILE_HEAD.pack(MAGIC, VERSION, len(blob)) + blob)
        self._fh.flush()
        self.frames = 0

    def write(
        self,
        *,
        t_ns: int,
        frame_index: int,
        map_id: int,
        state: str,
        n_keypoints: int,
        T_world_cam: NDArray[np.float64] | None,
        xy: NDArray[np.floating[Any]],
        point_id: NDArray[np.int64],
        octave: NDArray[np.integer[Any]],
        inlier: NDArray[np.bool_],
        stereo: NDArray[np.bool_],
    ) -> None:
        """Append one frame: ``xy (n, 2)`` and the ``(n,)`` columns of its matches."""
        if self._fh is None:
            raise ValueError(f"{self.path}: outlier log is closed")
        n = int(point_id.shape[0])
        e = np.zeros(n, ENTRY_DTYPE)
        e["x"] = xy[:, 0]
        e["y"] = xy[:, 1]
        e["point_id"] = point_id
        e["octave"] = octave
        e["inlier"] = inlier
        e["stereo"] = stereo
        pose = np.full(12, np.nan) if T_world_cam is None else T_world_cam[:3].reshape(-1)
        head = _REC_HEAD.pack(RECORD_MAGIC, n, int(t_ns), int(frame_index), int(map_id),
                              STATE_CODES[state], int(n_keypoints), *pose.tolist())
        body = head + e.tobytes()
        self._fh.write(body + _CRC.pack(zlib.crc32(body)))
        self._fh.flush()
        self.frames += 1

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> OutlierLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class OutlierLogReader:
    """Reads an outlier log: ``meta`` (the header JSON) and iteration over frame records."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise OutlierLogError(self.path, "no such outlier log")
        with self.path.open("rb") as fh:
            head = fh.read(_FILE_HEAD.size)
            if len(head) < _FILE_HEAD.size:
                raise OutlierLogError(self.path, "too short to be an outlier log")
            magic, version, meta_len = _FILE_HEAD.unpack(head)
            if magic != MAGIC:
                raise OutlierLogError(self.path, "not an outlier log (bad magic)")
            if version != VERSION:
                raise OutlierLogError(self.path, f"outlier log version {version}, expected "
                                      f"{VERSION}")
            blob = fh.read(meta_len)
        try:
            self.meta: dict[str, Any] = json.loads(blob.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise OutlierLogError(self.path, f"damaged header: {e}") from None
        self._data_start = _FILE_HEAD.size + meta_len
        self.torn = False

    def __iter__(self) -> Iterator[OutlierLogFrame]:
        with self.path.open("rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            fh.seek(self._data_start)
            index = 0
            while True:
                head = fh.read(_REC_HEAD.size)
                if not head:
                    return
                if len(head) < _REC_HEAD.size:
                    self._torn(index)
                    return
                magic, n, t_ns, fidx, map_id, state, nkp, *pose = _REC_HEAD.unpack(head)
                if magic != RECORD_MAGIC:
                    raise OutlierLogError(self.path, f"record {index}: bad record magic")
                want = n * ENTRY_DTYPE.itemsize + _CRC.size
                if want > size - fh.tell():  # never allocate for a count the file cannot hold
                    self._torn(index)
                    return
                raw = fh.read(want)
                if len(raw) < want:
                    self._torn(index)
                    return
                body, crc = raw[: -_CRC.size], _CRC.unpack(raw[-_CRC.size :])[0]
                if zlib.crc32(head + body) != crc:
                    raise OutlierLogError(self.path, f"record {index}: checksum mismatch")
                P = np.asarray(pose, np.float64)
                T = None
                if np.isfinite(P).all():
                    T = np.eye(4)
                    T[:3] = P.reshape(3, 4)
                yield OutlierLogFrame(int(t_ns), int(fidx), int(map_id),
                                      STATE_NAMES.get(state, "lost"), int(nkp), T,
                                      np.frombuffer(body, ENTRY_DTYPE).copy())
                index += 1

    def _torn(self, index: int) -> None:
        self.torn = True
        log.warning("%s: last record (%d) is incomplete (interrupted run); ignored",
                    self.path, index)

    def frames(self) -> list[OutlierLogFrame]:
        """All complete records."""
        return list(self)
