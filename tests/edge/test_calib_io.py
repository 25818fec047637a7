"""Calibration YAML ``edge.calibration/1``: exact round trip, determinism, one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from edge.calib.io import (
    StereoRectification,
    is_rectified_pair,
    load_calibration,
    load_rectification,
    save_calibration,
)
from edge.calib.rectify import compute_rectification
from edge.errors import CalibrationError
from tests.edge.stereo_fixtures import distorted_calibration, rectified_calibration


def test_round_trip_is_exact(tmp_path: Path) -> None:
    cal = distorted_calibration()
    rect = StereoRectification(np.eye(3), np.eye(3), np.arange(12.0).reshape(3, 4) + 1 / 3,
                               np.arange(12.0).reshape(3, 4))
    save_calibration(tmp_path / "c.yaml", cal)
    got = load_calibration(tmp_path / "c.yaml")
    assert got.left == cal.left and got.right == cal.right and got.rectified is False
    np.testing.assert_array_equal(got.T_right_left, cal.T_right_left)
    np.testing.assert_array_equal(got.T_body_left, cal.T_body_left)
    assert load_rectification(tmp_path / "c.yaml") is None
    save_calibration(tmp_path / "r.yaml", rectified_calibration())
    assert load_calibration(tmp_path / "r.yaml").rectified is True
    # a rectification that fails validation is refused, one that passes comes back exactly
    save_calibration(tmp_path / "bad.yaml", cal, rect)
    with pytest.raises(CalibrationError, match="must share K"):
        load_rectification(tmp_path / "bad.yaml")
    good = compute_rectification(cal)
    save_calibration(tmp_path / "good.yaml", cal, good)
    back = load_rectification(tmp_path / "good.yaml")
    assert back is not None
    for key in ("R_left", "R_right", "P_left", "P_right"):
        np.testing.assert_array_equal(getattr(back, key), getattr(good, key))


def test_same_calibration_same_bytes(tmp_path: Path) -> None:
    save_calibration(tmp_path / "a.yaml", distorted_calibration())
    save_calibration(tmp_path / "b.yaml", distorted_calibration())
    assert (tmp_path / "a.yaml").read_bytes() == (tmp_path / "b.yaml").read_bytes()
    assert not list(tmp_path.glob("*.tmp"))


def test_rectified_pair_detection() -> None:
    cal = rectified_calibration()
    assert is_rectified_pair(cal.left, cal.right, cal.T_right_left)
    d = distorted_calibration()
    assert not is_rectified_pair(d.left, d.right, d.T_right_left)
    T = cal.T_right_left.copy()
    T[1, 3] = 0.01  # vertical offset
    assert not is_rectified_pair(cal.left, cal.right, T)
    T = cal.T_right_left.copy()
    T[0, 3] = 0.12  # right camera on the left
    assert not is_rectified_pair(cal.left, cal.right, T)


def _doc() -> dict:
    return {
        "format": "edge.calibration/1",
        "rectified": False,
        "left": {"width": 64, "height": 48, "fx": 50.0, "fy": 50.0, "cx": 32.0, "cy": 24.0,
                 "distortion": [0.1, 0.0, 0.0, 0.0, 0.0]},
        "right": {"width": 64, "height": 48, "fx": 50.0, "fy": 50.0, "cx": 32.0, "cy": 24.0},
        "T_right_left": [[1, 0, 0, -0.1], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
    }


def _edit(doc: dict, dotted: str, value: object) -> dict:
    *parents, leaf = dotted.split(".")
    node = doc
    for p in parents:
        node = node[p]
    if value is KeyError:
        del node[leaf]
    else:
        node[leaf] = value
    return doc


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("format", "edge.calibration/2", "format is 'edge.calibration/2'"),
        ("left", KeyError, "missing key 'left'"),
        ("left.fx", KeyError, "missing key 'left.fx'"),
        ("left.fy", "big", r"left\.fy: expected a number, got 'big'"),
        ("right.fx", -3.0, r"right\.fx: focal length must be > 0"),
        ("left.cx", float("nan"), r"left\.cx: not a finite number"),
        ("right.width", 65, "left image is 64x48, right is 65x48"),
        ("left.height", 0, r"left\.height: expected a positive integer"),
        ("left.distortion", [0.1, 0.2], r"left\.distortion: expected 4 or 5 numbers"),
        ("T_right_left", [[1, 0, 0], [0, 1, 0]], "T_right_left: expected a 4x4 matrix"),
        ("T_right_left", [[2, 0, 0, -0.1], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
         "T_right_left: not a rotation"),
        ("T_right_left", [[1, 0, 0, -0.1], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]],
         r"T_right_left: last row must be \[0, 0, 0, 1\]"),
        ("T_right_left", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
         "baseline is zero"),
        ("rectified", True, "rectified: true, but the pair is not"),
        ("rectified", "yes", "rectified: expected true or false"),
    ],
)
def test_bad_calibration_names_file_and_problem(tmp_path: Path, key: str, value: object,
                                                match: str) -> None:
    path = tmp_path / "calibration.yaml"
    path.write_text(yaml.safe_dump(_edit(_doc(), key, value)))
    with pytest.raises(CalibrationError, match=match) as info:
        load_calibration(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


def test_valid_document_loads_and_broken_files_fail(tmp_path: Path) -> None:
    path = tmp_path / "calibration.yaml"
    path.write_text(yaml.safe_dump(_doc()))
    cal = load_calibration(path)
    assert cal.right.distortion == (0.0,) * 5 and cal.baseline_m == pytest.approx(0.1)
    path.write_text("left: [unclosed\n")
    with pytest.raises(CalibrationError, match="not valid YAML"):
        load_calibration(path)
    path.write_text("- just a list\n")
    with pytest.raises(CalibrationError, match="expected a YAML mapping"):
        load_calibration(path)
    with pytest.raises(CalibrationError, match="no such calibration file"):
        load_calibration(tmp_path / "missing.yaml")
