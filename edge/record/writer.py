"""``RecordingWriter``: writes the native recording format ``edge.recording/1``.

See ``recordings/README.md`` for the layout. The writer is crash safe: ``recording.yaml`` and
``calibration.yaml`` are written first (temporary file + rename); then, per frame, the optional
IMU rows, ground-truth pose and mask are appended and flushed, and last the frame's bytes and its
index row: the index row of ``frames.csv`` is the commit point of a frame. An interrupted
recording therefore replays up to its last complete frame.

Output is deterministic: the same frames and options give byte-identical files (no dates unless
passed in ``metadata``, insertion-ordered keys, ``repr``-exact floats).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np

from edge.calib.io import StereoRectification, dump_yaml, save_calibration, write_text_atomic
from edge.errors import RecordingError
from edge.record.framecodec import ENCODINGS, encode_mask, encode_stereo
from edge.trajectory import TumWriter
from edge.types import StereoCalibration, StereoFrame

log = logging.getLogger(__name__)

FORMAT = "edge.recording/1"
INDEX_HEADER = "t_ns,offset,size\n"
IMU_HEADER = "t_ns,gx,gy,gz,ax,ay,az\n"
#: Every file the format defines (``overwrite=True`` removes exactly these).
RECORDING_FILES = ("recording.yaml", "calibration.yaml", "frames.bin", "frames.csv", "masks.bin",
                   "masks.csv", "groundtruth.txt", "imu.csv")


def _plain(value: Any) -> Any:
    """``value`` with numpy scalars/arrays turned into Python numbers/lists (YAML-safe)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


class _IndexedBlobs:
    """An append-only ``.bin`` of records plus its ``t_ns,offset,size`` index ``.csv``."""

    def __init__(self, bin_path: Path, csv_path: Path) -> None:
        self._bin: IO[bytes] = bin_path.open("wb")
        self._csv: IO[str] = csv_path.open("w", encoding="ascii", newline="\n")
        self._csv.write(INDEX_HEADER)
        self._csv.flush()
        self._offset = 0

    def append(self, t_ns: int, data: bytes) -> None:
        self._bin.write(data)
        self._bin.flush()
        self._csv.write(f"{t_ns},{self._offset},{len(data)}\n")
        self._csv.flush()
        self._offset += len(data)

    def close(self) -> None:
        self._bin.close()
        self._csv.close()


class RecordingWriter:
    """Write :class:`~edge.types.StereoFrame` s into a native recording folder ``path``.

    ``encoding`` is one of ``jpeg`` (lossy, ``jpeg_quality``), ``png``, ``gray8``, ``yuyv``.
    ``rate_hz`` (nominal frame rate) and ``metadata`` (any YAML-safe mapping, e.g. the scene
    parameters and seed) go into ``recording.yaml``. ``rectification`` stores a camera's own
    rectification in ``calibration.yaml`` (else readers compute it with ``cv2.stereoRectify``).
    A folder that already holds a recording is refused unless ``overwrite``; the message names
    ``overwrite_option`` (e.g. ``--overwrite``) when the calling tool has one.
    """

    def __init__(self, path: Path, calibration: StereoCalibration, *, encoding: str = "jpeg",
                 jpeg_quality: int = 90, rate_hz: float | None = None,
                 metadata: dict[str, Any] | None = None, overwrite: bool = False,
                 rectification: StereoRectification | None = None,
                 overwrite_option: str | None = None) -> None:
        self.path = Path(path)
        if encoding not in ENCODINGS:
            raise RecordingError(self.path, f"unknown frame encoding {encoding!r}; "
                                 f"choose one of {', '.join(ENCODINGS)}")
        if not 1 <= int(jpeg_quality) <= 100:
            raise RecordingError(self.path, f"jpeg quality must be 1..100, got {jpeg_quality}")
        if rate_hz is not None and not rate_hz > 0:
            raise RecordingError(self.path, f"rate must be positive, got {rate_hz}")
        self._prepare_folder(overwrite, overwrite_option)
        self.calibration = calibration
        self.encoding = encoding
        self.jpeg_quality = int(jpeg_quality)
        self.width, self.height = calibration.left.size
        doc: dict[str, Any] = {"format": FORMAT, "frame_encoding": encoding}
        if encoding == "jpeg":
            doc["jpeg_quality"] = self.jpeg_quality
        doc.update(width=int(self.width), height=int(self.height),
                   rate_hz=None if rate_hz is None else float(rate_hz),
                   metadata=_plain(dict(metadata or {})))
        write_text_atomic(self.path / "recording.yaml", dump_yaml(doc))
        save_calibration(self.path / "calibration.yaml", calibration, rectification)
        self._frames: _IndexedBlobs | None = _IndexedBlobs(self.path / "frames.bin",
                                                           self.path / "frames.csv")
        self._masks: _IndexedBlobs | None = None
        self._gt: TumWriter | None = None
        self._imu: IO[str] | None = None
        self._last_t: int | None = None
        self._last_imu_t: int | None = None
        self.frames_written = 0

    def _prepare_folder(self, overwrite: bool, overwrite_option: str | None) -> None:
        if self.path.exists() and not self.path.is_dir():
            raise RecordingError(self.path, "exists and is not a folder")
        present = [n for n in RECORDING_FILES if (self.path / n).exists()]
        if present and not overwrite:
            how = (f"pass {overwrite_option} to replace it" if overwrite_option else
                   "delete it first to record over it")
            raise RecordingError(self.path, f"already holds a recording; choose another folder "
                                 f"or {how}")
        try:
            for name in present:
                (self.path / name).unlink()
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RecordingError(self.path, f"cannot write the recording folder: "
                                 f"{exc.strerror}") from None
        if not os.access(self.path, os.W_OK | os.X_OK):
            raise RecordingError(self.path, "the recording folder is not writable")

    def write(self, frame: StereoFrame) -> None:
        """Append ``frame`` with its ``imu``, ``gt_T_world_cam`` and ``gt_mask`` when present.

        Raises ``ValueError`` if the images do not match the calibration's size or ``t_ns`` is
        not after the previous frame's (a caller bug, not bad user input).
        """
        if self._frames is None:
            raise ValueError(f"{self.path}: recording writer is closed")
        size = (self.height, self.width)
        if frame.left.shape != size or frame.right.shape != size:
            raise ValueError(f"frame {frame.index}: images {frame.left.shape}/"
                             f"{frame.right.shape}, calibration says {size}")
        t_ns = int(frame.t_ns)
        if self._last_t is not None and t_ns <= self._last_t:
            raise ValueError(f"frame {frame.index}: t_ns {t_ns} is not after {self._last_t}")
        record = encode_stereo(frame.left, frame.right, self.encoding, self.jpeg_quality)
        if frame.imu is not None and len(frame.imu):
            self._write_imu(frame.imu)
        if frame.gt_T_world_cam is not None:
            if self._gt is None:
                self._gt = TumWriter(self.path / "groundtruth.txt", "--record")
            self._gt.write(t_ns, np.asarray(frame.gt_T_world_cam, dtype=np.float64))
        if frame.gt_mask is not None:
            if frame.gt_mask.shape != size:
                raise ValueError(f"frame {frame.index}: mask {frame.gt_mask.shape} is not {size}")
            if self._masks is None:
                self._masks = _IndexedBlobs(self.path / "masks.bin", self.path / "masks.csv")
            self._masks.append(t_ns, encode_mask(frame.gt_mask))
        self._frames.append(t_ns, record)
        self._last_t = t_ns
        self.frames_written += 1

    def _write_imu(self, imu: np.ndarray) -> None:
        rows = np.asarray(imu, dtype=np.float64).reshape(-1, 7)
        if self._imu is None:
            self._imu = (self.path / "imu.csv").open("w", encoding="ascii", newline="\n")
            self._imu.write(IMU_HEADER)
        lines = []
        for row in rows:
            t = int(row[0])
            if self._last_imu_t is not None and t <= self._last_imu_t:
                raise ValueError(f"IMU sample t_ns {t} is not after {self._last_imu_t}")
            self._last_imu_t = t
            lines.append(f"{t}," + ",".join(repr(float(v)) for v in row[1:]) + "\n")
        self._imu.write("".join(lines))
        self._imu.flush()

    def close(self) -> None:
        """Close every file; the recording stays valid (it was valid after every frame)."""
        for blobs in (self._frames, self._masks):
            if blobs is not None:
                blobs.close()
        if self._gt is not None:
            self._gt.close()
        if self._imu is not None:
            self._imu.close()
        self._frames = self._masks = None
        self._gt = None
        self._imu = None
        log.debug("%s: closed after %d frames", self.path, self.frames_written)

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
