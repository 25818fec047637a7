"""TUM trajectory files: ``t_s tx ty tz qx qy qz qw``, one pose per line.

Timestamps are kept as integer nanoseconds internally. Written files use 9 decimals so that the
nanosecond timestamps of the input frames survive a round trip exactly. Reading accepts any
number of decimals, ``#`` comments, blank lines, and spaces or commas as separators.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path
from types import TracebackType
from typing import IO

import numpy as np
from numpy.typing import NDArray

from edge.errors import InputError, TrajectoryError
from edge.output_paths import check_output_file
from edge.transforms import quat_xyzw_to_rotation, rotation_to_quat_xyzw


@dataclass(frozen=True)
class Trajectory:
    """Poses ``T_world_cam`` at strictly increasing times.

    ``t_ns``: ``(n,)`` int64; ``positions``: ``(n, 3)`` metres; ``quats_xyzw``: ``(n, 4)``.
    """

    t_ns: NDArray[np.int64]
    positions: NDArray[np.float64]
    quats_xyzw: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @property
    def t_s(self) -> NDArray[np.float64]:
        return self.t_ns.astype(np.float64) * 1e-9

    def matrices(self) -> NDArray[np.float64]:
        """``(n, 4, 4)`` homogeneous ``T_world_cam``."""
        T = np.tile(np.eye(4), (len(self), 1, 1))
        T[:, :3, :3] = quat_xyzw_to_rotation(self.quats_xyzw).reshape(-1, 3, 3)
        T[:, :3, 3] = self.positions
        return T

    @staticmethod
    def from_matrices(t_ns: NDArray[np.int64], T_world_cam: NDArray[np.float64]) -> Trajectory:
        T = np.asarray(T_world_cam, dtype=np.float64).reshape(-1, 4, 4)
        q = rotation_to_quat_xyzw(T[:, :3, :3]).reshape(-1, 4)
        return Trajectory(np.asarray(t_ns, dtype=np.int64), T[:, :3, 3].copy(), q)


_MAX_ABS_SECONDS = Decimal(2**63 - 1) / 1_000_000_000


def seconds_text_to_ns(text: str) -> int:
    """Exact conversion of a decimal seconds string (``"1403636579.763555584"``) to ns."""
    try:
        value = Decimal(text)
    except InvalidOperation as exc:
        raise ValueError(f"not a number: {text!r}") from exc
    if not value.is_finite():
        raise ValueError(f"not a finite number: {text!r}")
    # int64 nanoseconds; the exponent test first keeps Decimal arithmetic from overflowing
    if value.adjusted() > 10 or value.copy_abs() >= _MAX_ABS_SECONDS:
        raise ValueError(f"timestamp {text!r} is out of range (|t| < 9.2e9 s)")
    return int((value * 1_000_000_000).to_integral_value())


def format_tum_line(t_ns: int, T_world_cam: NDArray[np.float64]) -> str:
    """One TUM line (with trailing newline) for the pose at ``t_ns``."""
    q = rotation_to_quat_xyzw(T_world_cam[:3, :3])
    p = T_world_cam[:3, 3]
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return (
        f"{sec}.{nsec:09d} {p[0]:.9f} {p[1]:.9f} {p[2]:.9f} "
        f"{q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}\n"
    )


def read_tum(path: str | Path) -> Trajectory:
    """Read a TUM file; raise :class:`TrajectoryError` naming the file and line on bad input.

    The file must hold at least one pose, timestamps must strictly increase, and every
    quaternion must be non-zero.
    """
    path = Path(path)
    if path.is_dir():
        raise TrajectoryError(path, "is a folder, not a trajectory file (TUM: t tx ty tz qx qy "
                              "qz qw per line)")
    if not path.is_file():
        raise TrajectoryError(path, "no such trajectory file")
    t_list: list[int] = []
    rows: list[list[float]] = []
    with path.open("r", encoding="utf-8", errors="replace") as fh:
        for lineno, raw in enumerate(fh, start=1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.replace(",", " ").split()
            if len(parts) != 8:
                raise TrajectoryError(
                    path,
                    f"line {lineno}: expected 8 values 't tx ty tz qx qy qz qw', got {len(parts)}",
                )
            try:
                t = seconds_text_to_ns(parts[0])
                vals = [float(v) for v in parts[1:]]
            except ValueError as exc:
                raise TrajectoryError(path, f"line {lineno}: {exc}") from None
            if not all(np.isfinite(vals)):
                raise TrajectoryError(path, f"line {lineno}: non-finite value")
            with np.errstate(over="ignore"):
                qnorm = float(np.linalg.norm(vals[3:]))
            if qnorm < 1e-12:
                raise TrajectoryError(path, f"line {lineno}: zero quaternion")
            if not np.isfinite(qnorm) or max(abs(v) for v in vals) > 1e150:
                raise TrajectoryError(path, f"line {lineno}: value out of range")
            if t_list and t <= t_list[-1]:
                raise TrajectoryError(
                    path, f"line {lineno}: timestamp {parts[0]} is not after the previous one"
                )
            t_list.append(t)
            rows.append(vals)
    if not rows:
        raise TrajectoryError(path, "trajectory is empty (no pose lines)")
    arr = np.asarray(rows, dtype=np.float64)
    q = arr[:, 3:7] / np.linalg.norm(arr[:, 3:7], axis=1, keepdims=True)
    return Trajectory(np.asarray(t_list, dtype=np.int64), arr[:, :3].copy(), q)


def write_tum(path: str | Path, trajectory: Trajectory) -> None:
    """Write a whole trajectory atomically (temporary file, then rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    T = trajectory.matrices()
    with tmp.open("w", encoding="utf-8") as fh:
        for t, M in zip(trajectory.t_ns, T, strict=True):
            fh.write(format_tum_line(int(t), M))
    os.replace(tmp, path)


class TumWriter:
    """Streams poses to a TUM file, one flushed line per pose.

    An interrupted run leaves a valid file holding every pose written so far.
    """

    def __init__(self, path: str | Path, option: str = "--trajectory") -> None:
        """Create (truncate) ``path``, and its folder if needed.

        Raises:
            InputError: one line naming ``option`` (e.g. ``--trajectory``): the path is a
                folder or cannot be written.
        """
        self.path = check_output_file(path, option, make_parents=True)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh: IO[str] | None = self.path.open("w", encoding="utf-8")
        except OSError as exc:
            raise InputError(self.path, f"{option}: cannot write: {exc.strerror}") from None
        self.count = 0

    def write(self, t_ns: int, T_world_cam: NDArray[np.float64]) -> None:
        if self._fh is None:
            raise ValueError(f"{self.path}: writer is closed")
        self._fh.write(format_tum_line(t_ns, T_world_cam))
        self._fh.flush()
        self.count += 1

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> TumWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


__all__ = [
    "Trajectory",
    "TumWriter",
    "format_tum_line",
    "read_tum",
    "seconds_text_to_ns",
    "write_tum",
]
