"""Stereo calibration files, format ``edge.calibration/1`` (see ``recordings/README.md``).

:func:`load_calibration` validates everything a user can get wrong (missing keys, non-numbers,
non-positive focal lengths, left/right image sizes that differ, a non-rigid ``T_right_left``, a
pair declared rectified that is not) and raises :class:`~edge.errors.CalibrationError` with one
line naming the file and the problem. :func:`save_calibration` writes the same format
deterministically (stable key order, ``repr``-exact floats) via a temporary file and a rename.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from edge.errors import CalibrationError
from edge.types import CameraIntrinsics, StereoCalibration
from edge.yaml_errors import yaml_problem

FORMAT = "edge.calibration/1"
Matrix = NDArray[np.float64]

#: How far a declared-rectified pair may be from the ideal (rotation in radians, translation
#: off the x axis relative to the baseline, intrinsics relative difference).
RECTIFIED_TOLERANCE = 1e-6


@dataclass(frozen=True)
class StereoRectification:
    """What ``cv2.stereoRectify`` computes for a pair (or a camera stores on board).

    ``R_left``/``R_right``: ``(3, 3)`` rotations from each raw camera frame into its rectified
    frame; ``P_left``/``P_right``: ``(3, 4)`` projections of the rectified cameras, expressed in
    the rectified left frame (``P_right[0, 3] = -fx * baseline``).
    """

    R_left: Matrix
    R_right: Matrix
    P_left: Matrix
    P_right: Matrix


def _float(path: Path, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CalibrationError(path, f"{where}: expected a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise CalibrationError(path, f"{where}: not a finite number ({value!r})")
    return out


def _matrix(path: Path, where: str, value: Any, shape: tuple[int, int]) -> Matrix:
    rows, cols = shape
    if not isinstance(value, list) or len(value) != rows:
        raise CalibrationError(path, f"{where}: expected a {rows}x{cols} matrix (list of rows)")
    out = np.empty(shape, dtype=np.float64)
    for r, row in enumerate(value):
        if not isinstance(row, list) or len(row) != cols:
            raise CalibrationError(path, f"{where}: row {r} should hold {cols} numbers")
        for c, v in enumerate(row):
            out[r, c] = _float(path, f"{where}[{r}][{c}]", v)
    return out


def _require(path: Path, mapping: dict[str, Any], key: str, where: str) -> Any:
    if key not in mapping:
        raise CalibrationError(path, f"missing key '{where}{key}'")
    return mapping[key]


def _check_rotation(path: Path, where: str, R: Matrix) -> None:
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise CalibrationError(path, f"{where}: not a rotation (R·Rᵀ ≠ I or det < 0)")


def _check_rigid(path: Path, where: str, T: Matrix) -> None:
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
        raise CalibrationError(path, f"{where}: last row must be [0, 0, 0, 1]")
    _check_rotation(path, where, T[:3, :3])


def _camera(path: Path, doc: dict[str, Any], side: str) -> CameraIntrinsics:
    raw = _require(path, doc, side, "")
    if not isinstance(raw, dict):
        raise CalibrationError(path, f"'{side}' must be a mapping of width, height, fx, ...")
    sizes = {}
    for key in ("width", "height"):
        v = _require(path, raw, key, f"{side}.")
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise CalibrationError(path, f"{side}.{key}: expected a positive integer, got {v!r}")
        sizes[key] = v
    vals = {k: _float(path, f"{side}.{k}", _require(path, raw, k, f"{side}."))
            for k in ("fx", "fy", "cx", "cy")}
    for k in ("fx", "fy"):
        if vals[k] <= 0:
            raise CalibrationError(path, f"{side}.{k}: focal length must be > 0, got {vals[k]}")
    dist_raw = raw.get("distortion", [0.0] * 5)
    if not isinstance(dist_raw, list) or len(dist_raw) not in (4, 5):
        raise CalibrationError(
            path, f"{side}.distortion: expected 4 or 5 numbers (k1 k2 p1 p2 [k3]), got {dist_raw!r}"
        )
    dist = tuple(_float(path, f"{side}.distortion[{i}]", v) for i, v in enumerate(dist_raw))
    return CameraIntrinsics(sizes["width"], sizes["height"], vals["fx"], vals["fy"], vals["cx"],
                            vals["cy"], dist)


def is_rectified_pair(left: CameraIntrinsics, right: CameraIntrinsics, T_right_left: Matrix,
                      tol: float = RECTIFIED_TOLERANCE) -> bool:
    """True when the pair is already row-aligned: no distortion, equal intrinsics, and a
    ``T_right_left`` that is a pure translation along -x (within ``tol``)."""
    if any(abs(d) > tol for d in (*left.distortion, *right.distortion)):
        return False
    a = np.array([left.fx, left.fy, left.cx, left.cy])
    b = np.array([right.fx, right.fy, right.cx, right.cy])
    if left.size != right.size or np.any(np.abs(a - b) > tol * np.abs(a).max()):
        return False
    t = T_right_left[:3, 3]
    baseline = float(np.linalg.norm(t))
    if baseline <= 0 or t[0] >= 0:
        return False
    if abs(t[1]) > tol * baseline or abs(t[2]) > tol * baseline:
        return False
    return bool(np.abs(T_right_left[:3, :3] - np.eye(3)).max() <= tol)


def _read_yaml(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise CalibrationError(path, "no such calibration file")
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise CalibrationError(path, f"not valid YAML: {yaml_problem(exc)}") from None
    if not isinstance(doc, dict):
        raise CalibrationError(path, "expected a YAML mapping at the top level")
    return doc


def load_calibration(path: str | Path) -> StereoCalibration:
    """Read and validate an ``edge.calibration/1`` file."""
    path = Path(path)
    doc = _read_yaml(path)
    fmt = doc.get("format")
    if fmt != FORMAT:
        raise CalibrationError(path, f"format is {fmt!r}, expected '{FORMAT}'")
    left = _camera(path, doc, "left")
    right = _camera(path, doc, "right")
    if left.size != right.size:
        raise CalibrationError(
            path, f"left image is {left.width}x{left.height}, right is {right.width}x{right.height}"
        )
    T_rl = _matrix(path, "T_right_left", _require(path, doc, "T_right_left", ""), (4, 4))
    _check_rigid(path, "T_right_left", T_rl)
    if np.linalg.norm(T_rl[:3, 3]) < 1e-9:
        raise CalibrationError(path, "T_right_left: baseline is zero")
    T_bl = None
    if doc.get("T_body_left") is not None:
        T_bl = _matrix(path, "T_body_left", doc["T_body_left"], (4, 4))
        _check_rigid(path, "T_body_left", T_bl)
    rectified = doc.get("rectified", False)
    if not isinstance(rectified, bool):
        raise CalibrationError(path, f"rectified: expected true or false, got {rectified!r}")
    if rectified and not is_rectified_pair(left, right, T_rl):
        raise CalibrationError(
            path, "rectified: true, but the pair is not (needs zero distortion, equal intrinsics, "
            "and T_right_left a pure translation along -x)"
        )
    return StereoCalibration(left=left, right=right, T_right_left=T_rl, rectified=rectified,
                             T_body_left=T_bl)


def load_rectification(path: str | Path) -> StereoRectification | None:
    """The optional ``rectification`` block of a calibration file, validated; None if absent."""
    path = Path(path)
    block = _read_yaml(path).get("rectification")
    if block is None:
        return None
    if not isinstance(block, dict):
        raise CalibrationError(path, "rectification: expected a mapping of R_left, R_right, ...")
    mats: dict[str, Matrix] = {}
    for key, shape in (("R_left", (3, 3)), ("R_right", (3, 3)), ("P_left", (3, 4)),
                       ("P_right", (3, 4))):
        mats[key] = _matrix(path, f"rectification.{key}",
                            _require(path, block, key, "rectification."), shape)
    for key in ("R_left", "R_right"):
        _check_rotation(path, f"rectification.{key}", mats[key])
    P_l, P_r = mats["P_left"], mats["P_right"]
    if P_l[0, 0] <= 0 or P_l[1, 1] <= 0:
        raise CalibrationError(path, "rectification.P_left: focal length must be positive")
    if not np.allclose(P_l[:, :3], P_r[:, :3], atol=1e-9) or abs(P_r[1, 3]) > 1e-9:
        raise CalibrationError(
            path, "rectification: P_left and P_right must share K and differ only by -fx·baseline"
        )
    return StereoRectification(**mats)


def _floats(m: NDArray[np.float64]) -> list[Any]:
    """Nested lists of Python floats (PyYAML writes them with repr: exact round trip)."""
    return [[float(v) for v in row] for row in np.asarray(m, dtype=np.float64)]


def _camera_doc(cam: CameraIntrinsics) -> dict[str, Any]:
    return {"width": int(cam.width), "height": int(cam.height), "fx": float(cam.fx),
            "fy": float(cam.fy), "cx": float(cam.cx), "cy": float(cam.cy),
            "distortion": [float(d) for d in cam.distortion]}


def calibration_document(calibration: StereoCalibration,
                         rectification: StereoRectification | None = None) -> dict[str, Any]:
    """The calibration as a plain, ordered mapping (what :func:`save_calibration` writes)."""
    doc: dict[str, Any] = {
        "format": FORMAT,
        "rectified": bool(calibration.rectified),
        "left": _camera_doc(calibration.left),
        "right": _camera_doc(calibration.right),
        "T_right_left": _floats(calibration.T_right_left),
    }
    if calibration.T_body_left is not None:
        doc["T_body_left"] = _floats(calibration.T_body_left)
    if rectification is not None:
        doc["rectification"] = {k: _floats(getattr(rectification, k))
                                for k in ("R_left", "R_right", "P_left", "P_right")}
    return doc


def dump_yaml(doc: dict[str, Any]) -> str:
    """Deterministic YAML text: insertion order, flow-style leaf lists, repr floats."""
    return str(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=1000,
                              allow_unicode=True))


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through ``path.tmp`` and a rename (never a half file)."""
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def save_calibration(path: str | Path, calibration: StereoCalibration,
                     rectification: StereoRectification | None = None) -> None:
    """Write ``calibration`` (and an optional stored rectification) as ``edge.calibration/1``."""
    write_text_atomic(Path(path), dump_yaml(calibration_document(calibration, rectification)))
