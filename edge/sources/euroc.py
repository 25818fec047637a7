"""EuRoC ASL folders: :class:`EurocReader` (a ``StereoSource``); :func:`write_euroc` (from
:mod:`edge.record.euroc_writer`) exports frames in this layout.

Layout (``DIR/mav0/...`` or ``DIR`` itself being ``mav0``)::

    cam0/data.csv, cam0/data/*.png, cam0/sensor.yaml     left camera ("#timestamp [ns],filename")
    cam1/...                                             right camera
    imu0/data.csv                                        optional: t_ns, w_xyz (rad/s), a_xyz (m/s²)
    state_groundtruth_estimate0/data.csv                 optional: t_ns, p_RS_R xyz, q_RS wxyz, ...
    mask0/data.csv, mask0/data/*.png                     optional (this project's addition): left
                                                         ground-truth dynamic masks, 0 / 255

Left and right images are paired by equal timestamps (unpaired images are skipped and counted);
``reader[i]`` decodes the two PNGs at the same time, the right one in a worker thread.
The calibration comes from the two ``sensor.yaml`` (``T_BS`` places each camera in the body
frame): ``T_right_left = T_BS1⁻¹ · T_BS0``, ``T_body_left = T_BS0``. The pair counts as already
rectified when it has no distortion, equal intrinsics and a pure -x baseline (within 1e-6).
Ground truth is the BODY pose; the frame's left-camera pose is ``T_world_body · T_BS0``, taken at
an exact timestamp match or interpolated (linear position, slerp rotation) between the two
neighbouring samples when they are at most :data:`GT_MAX_GAP_FACTOR` median intervals apart;
otherwise (outside the ground truth, or in a gap) the frame has no pose.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import yaml
from numpy.typing import NDArray

from edge.calib.io import StereoRectification, is_rectified_pair
from edge.errors import RecordingError
from edge.record.euroc_writer import write_euroc
from edge.sources.base import StereoSource
from edge.sources.corrupt import SkipCounter, frames_skipping_corrupt
from edge.sources.recording import imu_between
from edge.transforms import invert_T, make_T, quat_xyzw_to_rotation
from edge.types import CameraIntrinsics, StereoCalibration, StereoFrame
from edge.yaml_errors import yaml_problem

log = logging.getLogger(__name__)

GT_MAX_GAP_FACTOR = 4.0
__all__ = ["EurocReader", "find_mav0", "load_sensor_yaml", "write_euroc"]


def find_mav0(path: Path) -> Path | None:
    """The ``mav0`` folder of an EuRoC directory (``path/mav0`` or ``path`` itself), or None."""
    for cand in (path / "mav0", path):
        if (cand / "cam0" / "data.csv").is_file():
            return cand
    return None


def read_csv_rows(path: Path, min_cols: int) -> list[tuple[int, list[str]]]:
    """``(line number, fields)`` of a EuRoC csv; ``#`` lines are comments; t_ns must increase."""
    if not path.is_file():
        raise RecordingError(path, "missing csv file")
    rows: list[tuple[int, list[str]]] = []
    last: int | None = None
    with path.open("r", encoding="utf-8", errors="replace") as fh:
        for lineno, raw in enumerate(fh, start=1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            parts = [p.strip() for p in line.split(",")]
            try:
                if len(parts) < min_cols:
                    raise ValueError
                t = int(parts[0])
            except ValueError:
                raise RecordingError(path, f"line {lineno}: expected an integer timestamp and "
                                     f"{min_cols - 1} more fields, got {line!r}") from None
            if last is not None and t <= last:
                raise RecordingError(path, f"line {lineno}: timestamp {t} is not after {last}")
            last = t
            rows.append((lineno, parts))
    return rows


def _numbers(path: Path, rows: list[tuple[int, list[str]]], cols: int) -> NDArray[np.float64]:
    out = np.empty((len(rows), cols), dtype=np.float64)
    for r, (lineno, parts) in enumerate(rows):
        try:
            out[r] = [float(p) for p in parts[1 : cols + 1]]
        except ValueError:
            raise RecordingError(path, f"line {lineno}: expected {cols} numbers after the "
                                 "timestamp") from None
    return out


def load_sensor_yaml(path: Path) -> tuple[CameraIntrinsics, NDArray[np.float64]]:
    """Intrinsics and ``T_BS`` (4x4, camera in body) of a EuRoC camera ``sensor.yaml``."""
    if not path.is_file():
        raise RecordingError(path, "missing sensor.yaml")
    text = path.read_text(encoding="utf-8", errors="replace")
    # the %YAML directive is blanked, not dropped, so error line numbers stay the file's
    text = "\n".join("" if ln.startswith("%YAML") else ln for ln in text.splitlines())
    try:
        doc = yaml.safe_load(text)
        res = [int(v) for v in doc["resolution"]]
        fu, fv, cu, cv = (float(v) for v in doc["intrinsics"])
        dist = tuple(float(v) for v in doc.get("distortion_coefficients") or [0.0] * 4)
        tbs = doc["T_BS"]
        T = np.asarray([float(v) for v in tbs["data"]], dtype=np.float64).reshape(
            int(tbs["rows"]), int(tbs["cols"]))
    except yaml.YAMLError as exc:
        raise RecordingError(path, f"not valid YAML: {yaml_problem(exc)}") from None
    except KeyError as exc:
        raise RecordingError(path, f"missing key {exc}") from None
    except (TypeError, ValueError):
        raise RecordingError(path, "resolution, intrinsics [fu, fv, cu, cv], distortion_"
                             "coefficients or T_BS {rows, cols, data} malformed") from None
    model = doc.get("distortion_model", "radial-tangential")
    if model not in ("radial-tangential", "radtan", "plumb_bob") or len(dist) not in (4, 5):
        raise RecordingError(path, f"only radial-tangential distortion (4 or 5 coefficients) is "
                             f"supported, got {model!r} with {len(dist)}")
    if len(res) != 2 or min(res) <= 0 or fu <= 0 or fv <= 0:
        raise RecordingError(path, "resolution and focal lengths must be positive")
    if T.shape != (4, 4) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-5):
        raise RecordingError(path, "T_BS must be a rigid 4x4 transform")
    return CameraIntrinsics(res[0], res[1], fu, fv, cu, cv, dist), T


def _sensor_rate(path: Path) -> float | None:
    """``rate_hz`` of a (valid) sensor.yaml, None when absent or not a positive number."""
    text = "\n".join(ln for ln in path.read_text(encoding="utf-8", errors="replace").splitlines()
                     if not ln.startswith("%YAML"))
    rate = yaml.safe_load(text).get("rate_hz")
    ok = isinstance(rate, int | float) and not isinstance(rate, bool) and rate > 0
    return float(rate) if ok else None


def _interpolate_pose(t_gt: NDArray[np.int64], p: NDArray[np.float64], q: NDArray[np.float64],
                      t: int, max_gap: float) -> NDArray[np.float64] | None:
    """``T_world_body`` at ``t`` (exact match, or interpolated inside a small gap), or None."""
    j = int(np.searchsorted(t_gt, t))
    if j < len(t_gt) and t_gt[j] == t:
        return make_T(quat_xyzw_to_rotation(q[j]), p[j])
    if j == 0 or j == len(t_gt) or t_gt[j] - t_gt[j - 1] > max_gap:
        return None
    a = (t - t_gt[j - 1]) / (t_gt[j] - t_gt[j - 1])
    q0, q1 = q[j - 1], q[j] if np.dot(q[j - 1], q[j]) >= 0 else -q[j]
    angle = np.arccos(np.clip(np.dot(q0, q1), -1.0, 1.0))
    if angle < 1e-9:
        qi = q0
    else:
        qi = (np.sin((1 - a) * angle) * q0 + np.sin(a * angle) * q1) / np.sin(angle)
    return make_T(quat_xyzw_to_rotation(qi), (1 - a) * p[j - 1] + a * p[j])


class EurocReader(StereoSource):
    """A EuRoC ASL folder as a ``StereoSource``; ``len(reader)`` and ``reader[i]`` work too."""

    def __init__(self, path: str | Path, *, masks: bool = True) -> None:
        """``masks`` False: frames carry no ground-truth mask (not read even where present)."""
        self.path = Path(path)
        self.read_masks = masks
        self._decoder: ThreadPoolExecutor | None = None
        mav0 = find_mav0(self.path)
        if mav0 is None:
            raise RecordingError(self.path, "not a EuRoC folder (no mav0/cam0/data.csv)")
        self.mav0 = mav0
        left, T_BS0 = load_sensor_yaml(mav0 / "cam0" / "sensor.yaml")
        right, T_BS1 = load_sensor_yaml(mav0 / "cam1" / "sensor.yaml")
        if left.size != right.size:
            raise RecordingError(mav0 / "cam1" / "sensor.yaml", f"resolution {right.size} differs "
                                 f"from cam0's {left.size}")
        T_rl = invert_T(T_BS1) @ T_BS0
        self._calibration = StereoCalibration(left, right, T_rl,
                                              rectified=is_rectified_pair(left, right, T_rl),
                                              T_body_left=T_BS0)
        self.rate_hz = _sensor_rate(mav0 / "cam0" / "sensor.yaml")
        self._pairs = self._pair_images()
        self.t_ns = np.asarray([t for t, _, _ in self._pairs], dtype=np.int64)
        self._masks = self._read_masks()
        self._gt = self._read_groundtruth(T_BS0)
        self.skipped = SkipCounter()  # unreadable pairs skipped while iterating
        imu_rows = self._optional_rows(mav0 / "imu0" / "data.csv", 7)
        self._imu = None if imu_rows is None else (
            np.asarray([int(r[1][0]) for r in imu_rows], dtype=np.int64),
            _numbers(mav0 / "imu0" / "data.csv", imu_rows, 6))

    def _cam_files(self, cam: str) -> dict[int, Path]:
        csv = self.mav0 / cam / "data.csv"
        files = {}
        missing: list[int] = []
        for lineno, parts in read_csv_rows(csv, 2):
            f = self.mav0 / cam / "data" / parts[1]
            if not f.is_file():
                missing.append(lineno)
                continue
            files[int(parts[0])] = f
        if missing:  # its pair is skipped (counted below with the unpaired ones)
            log.warning("%s: %d listed image(s) missing (first at line %d); their pairs are "
                        "skipped", csv, len(missing), missing[0])
        if not files and missing:
            raise RecordingError(csv, "no listed image exists")
        return files

    def _pair_images(self) -> list[tuple[int, Path, Path]]:
        lefts, rights = self._cam_files("cam0"), self._cam_files("cam1")
        self._left_times = set(lefts)
        pairs = [(t, f, rights[t]) for t, f in lefts.items() if t in rights]
        unpaired = len(lefts) + len(rights) - 2 * len(pairs)
        if not pairs:
            raise RecordingError(self.mav0, "cam0 and cam1 share no timestamp: no stereo pairs")
        if unpaired:
            log.warning("%s: skipped %d images without a partner of equal timestamp",
                        self.mav0, unpaired)
        return pairs

    @staticmethod
    def _optional_rows(path: Path, min_cols: int) -> list[tuple[int, list[str]]] | None:
        return read_csv_rows(path, min_cols) if path.exists() else None

    def _read_masks(self) -> dict[int, Path]:
        csv = self.mav0 / "mask0" / "data.csv"
        rows = self._optional_rows(csv, 2)
        masks: dict[int, Path] = {}
        for lineno, parts in rows or []:
            t, f = int(parts[0]), self.mav0 / "mask0" / "data" / parts[1]
            if t not in self._left_times:
                raise RecordingError(csv, f"line {lineno}: mask timestamp {t} matches no cam0 "
                                     "image")
            if not f.is_file():
                raise RecordingError(csv, f"line {lineno}: mask file {f} does not exist")
            masks[t] = f
        return masks

    def _read_groundtruth(self, T_BS0: NDArray[np.float64]) -> list[NDArray[np.float64] | None]:
        csv = self.mav0 / "state_groundtruth_estimate0" / "data.csv"
        rows = self._optional_rows(csv, 8)
        if rows is None:
            return [None] * len(self._pairs)
        t_gt = np.asarray([int(r[1][0]) for r in rows], dtype=np.int64)
        vals = _numbers(csv, rows, 7)
        q_xyzw = vals[:, [4, 5, 6, 3]]
        norms = np.linalg.norm(q_xyzw, axis=1)
        if np.any(norms < 1e-9):
            bad = rows[int(np.flatnonzero(norms < 1e-9)[0])][0]
            raise RecordingError(csv, f"line {bad}: zero quaternion")
        q_xyzw = q_xyzw / norms[:, None]
        gap = GT_MAX_GAP_FACTOR * float(np.median(np.diff(t_gt))) if len(t_gt) > 1 else 0.0
        poses = [_interpolate_pose(t_gt, vals[:, :3], q_xyzw, int(t), gap) for t in self.t_ns]
        return [None if T is None else T @ T_BS0 for T in poses]

    @property
    def calibration(self) -> StereoCalibration:
        return self._calibration

    @property
    def rectification(self) -> StereoRectification | None:
        return None

    def ground_truth(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """``(t_ns (m,), T_world_cam (m, 4, 4))`` at the frames that have a ground-truth pose
        (the left camera's, interpolated as ``reader[i].gt_T_world_cam``); no image is read."""
        keep = [i for i, T in enumerate(self._gt) if T is not None]
        T = np.asarray([self._gt[i] for i in keep], dtype=np.float64).reshape(-1, 4, 4)
        return self.t_ns[keep].copy(), T

    def __len__(self) -> int:
        return len(self._pairs)

    def _image(self, path: Path, size: tuple[int, int]) -> NDArray[np.uint8]:
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise RecordingError(path, "cannot read the image (not a PNG, or corrupt)")
        if (img.shape[1], img.shape[0]) != size:
            raise RecordingError(path, f"image is {img.shape[1]}x{img.shape[0]}, sensor.yaml "
                                 f"says {size[0]}x{size[1]}")
        return np.asarray(img, dtype=np.uint8)

    def __getitem__(self, i: int) -> StereoFrame:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"frame {i} out of range (folder has {n})")
        i %= n
        t, lf, rf = self._pairs[i]
        size = self._calibration.left.size
        mask_file = self._masks.get(t) if self.read_masks else None
        mask = None if mask_file is None else np.asarray(self._image(mask_file, size) > 127)
        imu = None if self._imu is None else imu_between(
            *self._imu, int(self.t_ns[i - 1]) if i else None, t)
        # The two PNGs decode at the same time (OpenCV releases the GIL while decoding).
        if self._decoder is None:
            self._decoder = ThreadPoolExecutor(1, thread_name_prefix="euroc-decode")
        right = self._decoder.submit(self._image, rf, size)
        left = self._image(lf, size)
        return StereoFrame(index=i, t_ns=t, left=left, right=right.result(), imu=imu,
                           gt_mask=mask, gt_T_world_cam=self._gt[i])

    def __iter__(self) -> Iterator[StereoFrame]:
        """Every pair in order; an unreadable image skips its pair, counted in :attr:`skipped`
        (see :mod:`edge.sources.corrupt`); ``reader[i]`` raises instead."""
        return frames_skipping_corrupt(len(self), self.__getitem__, self.path, self.skipped)

    def close(self) -> None:
        """Stop the decoding thread (no file is held open between frames); idempotent."""
        if self._decoder is not None:
            self._decoder.shutdown(wait=True)
            self._decoder = None
