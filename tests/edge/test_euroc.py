"""EuRoC ASL reader and exporter: same frames as the native recording, body→camera ground truth,
pairing, and one clear error per malformed input."""

from __future__ import annotations

import logging
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from edge.calib.rectify import Rectifier
from edge.errors import RecordingError
from edge.record.writer import RecordingWriter
from edge.sources.euroc import EurocReader, load_sensor_yaml, write_euroc
from edge.sources.recording import RecordingReader
from edge.sources.replay import open_replay
from edge.transforms import make_T, rotation_to_quat_xyzw, so3_exp
from edge.types import StereoCalibration, StereoFrame
from tests.edge.stereo_fixtures import (
    distorted_calibration,
    frames,
    rectified_calibration,
    render_dots,
    row_errors,
)

# cam0 of EuRoC V1_01_easy, as the dataset ships it (directive, comments, wrapped data list)
EUROC_SENSOR_YAML = """%YAML:1.0
---
# General sensor definitions.
sensor_type: camera
comment: VI-Sensor cam0 (MT9M034)

# Sensor extrinsics wrt. the body-frame.
T_BS:
  cols: 4
  rows: 4
  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
         0.0, 0.0, 0.0, 1.0]

# Camera specific definitions.
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv
distortion_model: radial-tangential
distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
"""


def _native_and_euroc(tmp_path: Path, cal: StereoCalibration, n: int = 3) -> tuple[Path, Path]:
    src = frames(cal, n)
    with RecordingWriter(tmp_path / "native", cal, encoding="png") as w:
        for f in src:
            w.write(f)
    with RecordingReader(tmp_path / "native") as r:
        assert write_euroc(tmp_path / "euroc", r, r.calibration, rate_hz=20.0) == n
    return tmp_path / "native", tmp_path / "euroc"


@pytest.mark.parametrize("make_cal", [rectified_calibration, distorted_calibration])
def test_native_and_euroc_export_give_the_same_rectified_frames(tmp_path: Path,
                                                                make_cal: object) -> None:
    cal = make_cal()  # type: ignore[operator]
    native, euroc = _native_and_euroc(tmp_path, cal)
    with RecordingReader(native) as a, EurocReader(euroc) as b:
        assert len(a) == len(b) == 3
        assert b.calibration.rectified == cal.rectified and b.rate_hz == 20.0
        ra, rb = Rectifier(a.calibration), Rectifier(b.calibration)
        assert rb.camera.bf == pytest.approx(ra.camera.bf, rel=1e-12)
        for fa, fb in zip(a, b, strict=True):
            fa, fb = ra.rectify(fa), rb.rectify(fb)
            assert fa.t_ns == fb.t_ns
            np.testing.assert_array_equal(fa.left, fb.left)
            np.testing.assert_array_equal(fa.right, fb.right)
            np.testing.assert_array_equal(fa.gt_mask, fb.gt_mask)
            np.testing.assert_array_equal(fa.imu, fb.imu)
            assert fa.gt_T_world_cam is not None and fb.gt_T_world_cam is not None
            np.testing.assert_allclose(fb.gt_T_world_cam, fa.gt_T_world_cam, atol=1e-12)


def test_unrectified_euroc_pair_is_rectified_to_equal_rows(tmp_path: Path) -> None:
    cal = distorted_calibration()
    left, right = render_dots(cal, z_m=2.0)
    write_euroc(tmp_path / "e", [StereoFrame(0, 5, left, right)], cal)
    with EurocReader(tmp_path / "e") as r:
        assert not r.calibration.rectified
        rect = Rectifier(r.calibration, r.rectification)
        frame = rect.rectify(r[0])
    dy = row_errors(frame.left, frame.right, rect.camera.bf / 2.0)
    assert len(dy) > 100 and np.abs(dy).max() < 0.5


def test_reads_a_real_euroc_sensor_yaml(tmp_path: Path) -> None:
    (tmp_path / "sensor.yaml").write_text(EUROC_SENSOR_YAML)
    cam, T_BS = load_sensor_yaml(tmp_path / "sensor.yaml")
    assert (cam.width, cam.height, cam.fx, cam.cy) == (752, 480, 458.654, 248.375)
    assert cam.distortion == (-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05)
    assert T_BS[0, 3] == -0.0216401454975 and T_BS[2, 0] == -0.0257744366974


def _write_gt(euroc: Path, rows: list[tuple[int, np.ndarray]]) -> None:
    lines = ["#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
             "q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1]\n"]
    for t, T in rows:
        x, y, z, w = (float(v) for v in rotation_to_quat_xyzw(T[:3, :3]))
        p = [float(v) for v in T[:3, 3]]
        lines.append(f"{t},{p[0]!r},{p[1]!r},{p[2]!r},{w!r},{x!r},{y!r},{z!r},0,0,0\n")
    (euroc / "mav0/state_groundtruth_estimate0/data.csv").write_text("".join(lines))


def test_groundtruth_is_the_body_pose_moved_to_the_left_camera(tmp_path: Path) -> None:
    cal = distorted_calibration(64, 48)  # has a T_body_left
    _, euroc = _native_and_euroc(tmp_path, cal, n=3)
    t = EurocReader(euroc).t_ns
    # body poses at 200 Hz-like samples: frame 0 exact, frame 1 halfway, frame 2 in a gap
    T_a = make_T(so3_exp(np.array([0.0, 0.0, 0.2])), np.array([1.0, 0.0, 0.0]))
    T_b = make_T(so3_exp(np.array([0.0, 0.0, 0.4])), np.array([3.0, 2.0, 0.0]))
    dt = int(t[1] - t[0])
    rows = [(int(t[0]), T_a), (int(t[1]) - dt // 4, T_a), (int(t[1]) + dt // 4, T_b),
            (int(t[2]) + 10 * dt, T_b)]
    _write_gt(euroc, rows)
    r = EurocReader(euroc)
    T_bs0 = cal.T_body_left
    assert T_bs0 is not None
    got0, got1 = r[0].gt_T_world_cam, r[1].gt_T_world_cam
    assert got0 is not None and got1 is not None
    np.testing.assert_allclose(got0, T_a @ T_bs0, atol=1e-12)
    T_mid = make_T(so3_exp(np.array([0.0, 0.0, 0.3])), np.array([2.0, 1.0, 0.0]))
    np.testing.assert_allclose(got1, T_mid @ T_bs0, atol=1e-9)
    assert r[2].gt_T_world_cam is None


def test_unpaired_images_are_skipped_and_counted(tmp_path: Path,
                                                 caplog: pytest.LogCaptureFixture) -> None:
    _, euroc = _native_and_euroc(tmp_path, rectified_calibration(), n=3)
    csv = euroc / "mav0/cam1/data.csv"
    lines = csv.read_text().splitlines(keepends=True)
    csv.write_text(lines[0] + lines[1] + lines[3])  # the right image of frame 1 is lost
    with caplog.at_level(logging.WARNING):
        r = EurocReader(euroc)
    assert len(r) == 2 and "skipped 1 images" in caplog.text
    csv.write_text(lines[0])
    with pytest.raises(RecordingError, match="share no timestamp"):
        EurocReader(euroc)


def test_mav0_folder_itself_is_accepted(tmp_path: Path) -> None:
    _, euroc = _native_and_euroc(tmp_path, rectified_calibration(), n=2)
    assert len(EurocReader(euroc / "mav0")) == 2


@pytest.mark.parametrize(
    ("rel", "edit", "match"),
    [
        ("cam1/data.csv", None, r"cam1/data\.csv: missing csv file"),
        ("cam1/sensor.yaml", None, r"cam1/sensor\.yaml: missing sensor\.yaml"),
        ("cam0/data.csv", "#timestamp [ns],filename\nabc,x.png\n", "line 2: expected an integer"),
        ("cam0/data.csv", "#t\n1000000000\n", "line 2: expected an integer timestamp and 1"),
        ("cam0/data.csv", "#t\n1050000000,1050000000.png\n1000000000,1000000000.png\n",
         "line 3: timestamp 1000000000 is not after 1050000000"),
        ("cam0/data.csv", "#t\n1000000000,nothere.png\n", "no listed image exists"),
        ("cam1/sensor.yaml", "%YAML:1.0\nresolution: [64, 48]\n", "missing key 'intrinsics'"),
        ("cam1/sensor.yaml", "%YAML:1.0\nT_BS: [\n", r"sensor\.yaml: not valid YAML"),
        ("imu0/data.csv", "#t\n1,2,3,4,5,6,x\n", r"imu0/data\.csv: line 2: expected 6 numbers"),
        ("state_groundtruth_estimate0/data.csv", "#t\n1,0,0,0,0,0,0,0\n", "line 2: zero quatern"),
        ("mask0/data.csv", "#t\n77,77.png\n", "line 2: mask timestamp 77 matches no cam0"),
    ],
)
def test_bad_euroc_input_names_the_file(tmp_path: Path, rel: str, edit: str | None,
                                        match: str) -> None:
    _, euroc = _native_and_euroc(tmp_path, rectified_calibration(64, 48), n=2)
    target = euroc / "mav0" / rel
    if edit is None:
        target.unlink()
    else:
        target.write_text(edit)
    with pytest.raises(RecordingError, match=match) as info:
        EurocReader(euroc)
    assert "\n" not in str(info.value)


def test_unreadable_or_wrong_size_png_is_named(tmp_path: Path) -> None:
    _, euroc = _native_and_euroc(tmp_path, rectified_calibration(64, 48), n=2)
    files = sorted((euroc / "mav0/cam1/data").iterdir())
    files[0].write_bytes(b"not a png")
    cv2.imwrite(str(files[1]), np.zeros((10, 10), np.uint8))
    r = EurocReader(euroc)
    with pytest.raises(RecordingError, match=re.escape(f"{files[0]}: cannot read the image")):
        r[0]
    with pytest.raises(RecordingError, match=r"image is 10x10, sensor\.yaml says 64x48"):
        r[1]
    with pytest.raises(RecordingError, match="not a EuRoC folder"):
        EurocReader(tmp_path)


def test_export_refuses_to_overwrite(tmp_path: Path) -> None:
    native, euroc = _native_and_euroc(tmp_path, rectified_calibration(64, 48), n=1)
    with RecordingReader(native) as r, pytest.raises(RecordingError, match="already exists"):
        write_euroc(euroc, r, r.calibration)


def test_masks_false_leaves_the_ground_truth_masks_unread(tmp_path: Path) -> None:
    """The runtime decodes the masks only for --mask gt: both readers skip them on request and
    keep everything else."""
    native, euroc = _native_and_euroc(tmp_path, rectified_calibration())
    for path in (native, euroc):
        with open_replay(path) as full, open_replay(path, masks=False) as bare:
            for fa, fb in zip(full, bare, strict=True):
                assert fa.gt_mask is not None and fa.gt_mask.any() and fb.gt_mask is None
                np.testing.assert_array_equal(fa.left, fb.left)
                assert fb.gt_T_world_cam is not None
