"""``RecordingReader``: the native recording format ``edge.recording/1`` as a ``StereoSource``.

Everything is validated when the recording is opened (``recording.yaml``, ``calibration.yaml``,
the indexes, masks, ground truth, IMU); bad input raises :class:`~edge.errors.RecordingError`
(or ``CalibrationError`` / ``TrajectoryError``) with one line naming the file and the row. A torn
last index row, the trace of an interrupted recording, is dropped with a warning.

Frames are decoded on demand from a memory map, so ``reader[i]`` is random access and cheap.
Each frame carries its ground-truth pose (exact ``t_ns`` match in ``groundtruth.txt``), its mask
(``masks.csv``) and the IMU samples with ``t_prev < t <= t_frame`` (all samples up to the first
frame for frame 0); ``imu`` is None when the recording has no ``imu.csv``.
"""

from __future__ import annotations

import contextlib
import logging
import mmap
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from edge.calib.io import StereoRectification, load_calibration, load_rectification
from edge.errors import RecordingError, TrajectoryError
from edge.record.framecodec import (
    ENCODINGS,
    FrameCodecError,
    decode_mask,
    decode_stereo,
    record_size,
)
from edge.record.writer import FORMAT, IMU_HEADER, INDEX_HEADER
from edge.sources.base import StereoSource
from edge.sources.corrupt import SkipCounter, frames_skipping_corrupt
from edge.trajectory import read_tum
from edge.types import StereoCalibration, StereoFrame
from edge.yaml_errors import yaml_problem

log = logging.getLogger(__name__)

Index = tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]


def _complete_lines(path: Path) -> list[str]:
    """The file's lines without their newline; a torn last line is dropped with a warning."""
    text = path.read_bytes().decode("ascii", errors="replace")
    lines = text.split("\n")
    if lines[-1]:
        log.warning("%s: dropping a torn last row %r (interrupted recording?)", path, lines[-1])
    return lines[:-1]


def read_index(csv_path: Path, data_size: int) -> Index:
    """``(t_ns, offset, size)`` int64 arrays of an index; rows must point inside the data file."""
    if not csv_path.is_file():
        raise RecordingError(csv_path, "missing index file")
    lines = _complete_lines(csv_path)
    if not lines or lines[0] + "\n" != INDEX_HEADER:
        raise RecordingError(csv_path, f"first line must be the header '{INDEX_HEADER.strip()}'")
    rows: list[tuple[int, int, int]] = []
    for lineno, line in enumerate(lines[1:], start=2):
        parts = line.split(",")
        try:
            t, off, size = (int(p) for p in parts)
        except ValueError:
            raise RecordingError(csv_path, f"row {lineno}: expected three integers "
                                 f"'t_ns,offset,size', got {line!r}") from None
        if off < 0 or size <= 0:
            raise RecordingError(csv_path, f"row {lineno}: offset {off} / size {size} invalid")
        if off + size > data_size:
            if lineno == len(lines):
                log.warning("%s: dropping the last row, its bytes end past the data file "
                            "(interrupted recording?)", csv_path)
                break
            raise RecordingError(csv_path, f"row {lineno}: bytes {off}..{off + size} lie "
                                 f"outside the data file ({data_size} bytes)")
        if rows and t <= rows[-1][0]:
            raise RecordingError(csv_path, f"row {lineno}: t_ns {t} is not after the previous "
                                 f"row's {rows[-1][0]}")
        rows.append((t, off, size))
    arr = np.asarray(rows, dtype=np.int64).reshape(-1, 3)
    return arr[:, 0].copy(), arr[:, 1].copy(), arr[:, 2].copy()


def read_imu_csv(path: Path) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """``(t_ns (n,), values (n, 6))`` from an ``imu.csv`` (gx gy gz ax ay az)."""
    lines = _complete_lines(path)
    if not lines or lines[0] + "\n" != IMU_HEADER:
        raise RecordingError(path, f"first line must be the header '{IMU_HEADER.strip()}'")
    ts: list[int] = []
    vals: list[list[float]] = []
    for lineno, line in enumerate(lines[1:], start=2):
        parts = line.split(",")
        try:
            if len(parts) != 7:
                raise ValueError
            t = int(parts[0])
            v = [float(p) for p in parts[1:]]
        except ValueError:
            raise RecordingError(path, f"row {lineno}: expected 't_ns' and 6 numbers, "
                                 f"got {line!r}") from None
        if ts and t <= ts[-1]:
            raise RecordingError(path, f"row {lineno}: t_ns {t} is not after {ts[-1]}")
        ts.append(t)
        vals.append(v)
    return np.asarray(ts, dtype=np.int64), np.asarray(vals, dtype=np.float64).reshape(-1, 6)


def imu_between(ts: NDArray[np.int64], vals: NDArray[np.float64], t_prev: int | None,
                t_ns: int) -> NDArray[np.float64]:
    """``(n, 7)`` rows ``t_ns, gx..az`` of the samples with ``t_prev < t <= t_ns`` (no lower
    bound when ``t_prev`` is None)."""
    lo = 0 if t_prev is None else int(np.searchsorted(ts, t_prev, side="right"))
    hi = int(np.searchsorted(ts, t_ns, side="right"))
    out = np.empty((max(hi - lo, 0), 7), dtype=np.float64)
    out[:, 0] = ts[lo:hi]
    out[:, 1:] = vals[lo:hi]
    return out


class _Blobs:
    """Read-only memory map of a ``.bin`` file (empty files need no map)."""

    def __init__(self, path: Path) -> None:
        if not path.is_file():
            raise RecordingError(path, "missing data file")
        self.path = path
        self.size = path.stat().st_size
        self._fh = path.open("rb")
        self._map = mmap.mmap(self._fh.fileno(), 0, access=mmap.ACCESS_READ) if self.size else None

    def view(self, offset: int, size: int) -> NDArray[np.uint8]:
        assert self._map is not None
        return np.frombuffer(self._map, dtype=np.uint8, count=size, offset=offset)

    def close(self) -> None:
        if self._map is not None:
            # A frame may still view the map (a record read without a copy, or one in flight in
            # the runtime's worker thread); then the map is released with the last such frame.
            with contextlib.suppress(BufferError):
                self._map.close()
            self._map = None
        self._fh.close()


class RecordingReader(StereoSource):
    """A native recording folder; ``len(reader)``, ``reader[i]`` and iteration yield frames."""

    def __init__(self, path: str | Path, *, masks: bool = True) -> None:
        """``masks`` False: frames carry no ground-truth mask (``gt_mask`` None) even when the
        recording has them: they are not decoded (a 1280x720 PNG per frame)."""
        self.path = Path(path)
        self.read_masks = masks
        self.skipped = SkipCounter()  # damaged frames skipped while iterating
        if not self.path.is_dir():
            raise RecordingError(self.path, "no such recording folder")
        self._read_header(self.path / "recording.yaml")
        self._calibration = load_calibration(self.path / "calibration.yaml")
        self._rectification = load_rectification(self.path / "calibration.yaml")
        if (self.width, self.height) != self._calibration.left.size:
            cw, ch = self._calibration.left.size
            raise RecordingError(self.path / "recording.yaml", f"image size {self.width}x"
                                 f"{self.height} differs from calibration.yaml's {cw}x{ch}")
        self._frames = _Blobs(self.path / "frames.bin")
        self._masks: _Blobs | None = None
        try:
            self._read_indexes()
        except BaseException:
            self.close()
            raise

    def _read_indexes(self) -> None:
        self.t_ns, self._offsets, self._sizes = read_index(self.path / "frames.csv",
                                                           self._frames.size)
        fixed = record_size(self.encoding, self.width, self.height)
        if fixed is not None and np.any(self._sizes != fixed):
            row = int(np.flatnonzero(self._sizes != fixed)[0]) + 2
            raise RecordingError(self.path / "frames.csv",
                                 f"row {row}: a {self.encoding} record must be {fixed} bytes")
        self._mask_rows = self._open_masks()
        self._gt = self._read_groundtruth()
        imu_path = self.path / "imu.csv"
        self._imu = read_imu_csv(imu_path) if imu_path.is_file() else None

    def _read_header(self, path: Path) -> None:
        if not path.is_file():
            raise RecordingError(path, "missing recording.yaml (is this a native recording?)")
        try:
            doc = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (yaml.YAMLError, UnicodeDecodeError) as exc:
            raise RecordingError(path, f"not valid YAML: {yaml_problem(exc)}") from None
        if not isinstance(doc, dict):
            raise RecordingError(path, "expected a YAML mapping")
        if doc.get("format") != FORMAT:
            raise RecordingError(path, f"format is {doc.get('format')!r}, expected '{FORMAT}'")
        if doc.get("frame_encoding") not in ENCODINGS:
            raise RecordingError(path, f"frame_encoding {doc.get('frame_encoding')!r} is not one "
                                 f"of {', '.join(ENCODINGS)}")
        self.encoding: str = doc["frame_encoding"]
        for key in ("width", "height"):
            v = doc.get(key)
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                raise RecordingError(path, f"{key}: expected a positive integer, got {v!r}")
        self.width: int = doc["width"]
        self.height: int = doc["height"]
        rate = doc.get("rate_hz")
        if rate is not None and (isinstance(rate, bool) or not isinstance(rate, int | float)
                                 or rate <= 0):
            raise RecordingError(path, f"rate_hz: expected a positive number or null, got {rate!r}")
        self.rate_hz: float | None = None if rate is None else float(rate)
        meta = doc.get("metadata") or {}
        if not isinstance(meta, dict):
            raise RecordingError(path, "metadata: expected a mapping")
        self.metadata: dict[str, Any] = meta

    def _open_masks(self) -> NDArray[np.int64]:
        """Open ``masks.bin`` if present; the mask row of each frame (-1: none)."""
        rows = np.full(len(self.t_ns), -1, dtype=np.int64)
        if not (self.path / "masks.csv").exists() and not (self.path / "masks.bin").exists():
            return rows
        self._masks = _Blobs(self.path / "masks.bin")
        t, self._mask_offsets, self._mask_sizes = read_index(self.path / "masks.csv",
                                                             self._masks.size)
        where = np.searchsorted(self.t_ns, t)
        after_last: list[int] = []
        for r, (ti, w) in enumerate(zip(t, where, strict=True)):
            if w < len(self.t_ns) and self.t_ns[w] == ti:
                rows[w] = r
            elif len(self.t_ns) == 0 or ti > self.t_ns[-1]:
                after_last.append(r + 2)
            else:
                raise RecordingError(self.path / "masks.csv",
                                     f"row {r + 2}: t_ns {ti} matches no frame in frames.csv")
        if after_last:  # said once, with the count (an interrupted recording)
            span = (f"row {after_last[0]}" if len(after_last) == 1 else
                    f"rows {after_last[0]}..{after_last[-1]}")
            log.warning("%s: dropping %d mask row(s) (%s) after the last frame (interrupted "
                        "recording?)", self.path / "masks.csv", len(after_last), span)
        return rows

    def _read_groundtruth(self) -> dict[int, NDArray[np.float64]]:
        path = self.path / "groundtruth.txt"
        if not path.is_file():
            return {}
        data = path.read_bytes()
        if data and not data.endswith(b"\n"):
            log.warning("%s: dropping a torn last line (interrupted recording?)", path)
            with tempfile.TemporaryDirectory() as tmp:
                trimmed = Path(tmp) / path.name
                trimmed.write_bytes(data[: data.rfind(b"\n") + 1])
                try:
                    traj = read_tum(trimmed)
                except TrajectoryError as exc:
                    raise TrajectoryError(path, exc.problem) from None
        else:
            traj = read_tum(path)
        return {int(t): T for t, T in zip(traj.t_ns, traj.matrices(), strict=True)}

    @property
    def calibration(self) -> StereoCalibration:
        return self._calibration

    @property
    def rectification(self) -> StereoRectification | None:
        return self._rectification

    @property
    def has_masks(self) -> bool:
        return bool(np.any(self._mask_rows >= 0))

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    def __getitem__(self, i: int) -> StereoFrame:
        """Frame ``i`` (negative counts from the end), decoded with its ground truth and IMU."""
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"frame {i} out of range (recording has {n})")
        i %= n
        t = int(self.t_ns[i])
        try:
            left, right = decode_stereo(self._frames.view(int(self._offsets[i]),
                                                          int(self._sizes[i])),
                                        self.encoding, self.width, self.height)
            mask = None
            if self.read_masks and self._masks is not None and self._mask_rows[i] >= 0:
                r = int(self._mask_rows[i])
                mask = decode_mask(self._masks.view(int(self._mask_offsets[r]),
                                                    int(self._mask_sizes[r])),
                                   self.width, self.height)
        except FrameCodecError as exc:
            raise RecordingError(self.path, f"frame {i} (t_ns {t}): {exc}") from None
        return StereoFrame(index=i, t_ns=t, left=left, right=right, imu=self._imu_between(i),
                           gt_mask=mask, gt_T_world_cam=self._gt.get(t))

    def _imu_between(self, i: int) -> NDArray[np.float64] | None:
        if self._imu is None:
            return None
        return imu_between(*self._imu, int(self.t_ns[i - 1]) if i else None, int(self.t_ns[i]))

    def __iter__(self) -> Iterator[StereoFrame]:
        """Every frame in order; a frame whose bytes do not decode is skipped and counted in
        :attr:`skipped` (see :mod:`edge.sources.corrupt`); ``reader[i]`` raises instead."""
        return frames_skipping_corrupt(len(self), self.__getitem__, self.path, self.skipped)

    def close(self) -> None:
        self._frames.close()
        if self._masks is not None:
            self._masks.close()
            self._masks = None
