"""Export stereo frames as a EuRoC ASL folder (``mav0/cam0|cam1|imu0|...``), see
:mod:`edge.sources.euroc` for the layout the reader expects.

The export is what tests and users need to hand a native recording to tools that read EuRoC:
lossless PNG images named ``<t_ns>.png``, ``sensor.yaml`` with the ``%YAML:1.0`` directive EuRoC
files carry, body-frame ground truth, IMU, and this project's ``mask0`` for ground-truth masks.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from numpy.typing import NDArray

from edge.errors import RecordingError
from edge.transforms import invert_T, rotation_to_quat_xyzw
from edge.types import CameraIntrinsics, StereoCalibration, StereoFrame


def _sensor_yaml(cam: CameraIntrinsics, T_BS: NDArray[np.float64], name: str,
                 rate_hz: float | None) -> str:
    doc: dict[str, Any] = {
        "sensor_type": "camera", "comment": f"{name}, exported by edge-slam",
        "T_BS": {"cols": 4, "rows": 4, "data": [float(v) for v in T_BS.ravel()]},
        "rate_hz": rate_hz, "resolution": [int(cam.width), int(cam.height)],
        "camera_model": "pinhole",
        "intrinsics": [float(cam.fx), float(cam.fy), float(cam.cx), float(cam.cy)],
        "distortion_model": "radial-tangential",
        "distortion_coefficients": [float(d) for d in cam.distortion],
    }
    return "%YAML:1.0\n---\n" + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None,
                                                width=1000)


def write_euroc(path: str | Path, frames: Iterable[StereoFrame], calibration: StereoCalibration,
                *, rate_hz: float | None = None, overwrite: bool = False) -> int:
    """Write ``frames`` (as captured, with their ground truth) as a EuRoC folder ``path/mav0``.

    Images become ``<t_ns>.png``; poses become body poses ``T_world_cam · T_BS0⁻¹``; masks go to
    ``mask0``; IMU samples to ``imu0``. Returns the number of frames written. A folder that
    already holds ``mav0`` is refused unless ``overwrite`` (then its files are replaced).
    """
    mav0 = Path(path) / "mav0"
    if mav0.exists() and not overwrite:
        raise RecordingError(mav0, "already exists; choose another folder or delete it first")
    T_BS0 = calibration.T_body_left if calibration.T_body_left is not None else np.eye(4)
    T_BS1 = T_BS0 @ invert_T(calibration.T_right_left)
    files: dict[str, Any] = {}

    def stream(rel: str, header: str) -> Any:
        if rel not in files:
            (mav0 / rel).parent.mkdir(parents=True, exist_ok=True)
            files[rel] = (mav0 / rel).open("w", encoding="ascii", newline="\n")
            files[rel].write(header)
        return files[rel]

    for cam, T, name in ((calibration.left, T_BS0, "cam0"), (calibration.right, T_BS1, "cam1")):
        (mav0 / name / "data").mkdir(parents=True, exist_ok=True)
        (mav0 / name / "sensor.yaml").write_text(_sensor_yaml(cam, T, name, rate_hz))
    count = 0
    try:
        for f in frames:
            name = f"{int(f.t_ns)}.png"
            for folder, img in (("cam0", f.left), ("cam1", f.right)):
                if not cv2.imwrite(str(mav0 / folder / "data" / name), img):
                    raise RecordingError(mav0 / folder / "data" / name, "cannot write the image")
                stream(f"{folder}/data.csv", "#timestamp [ns],filename\n").write(
                    f"{f.t_ns},{name}\n")
            if f.gt_mask is not None:
                (mav0 / "mask0" / "data").mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(mav0 / "mask0" / "data" / name),
                            np.where(f.gt_mask, 255, 0).astype(np.uint8))
                stream("mask0/data.csv", "#timestamp [ns],filename\n").write(f"{f.t_ns},{name}\n")
            if f.gt_T_world_cam is not None:
                T_wb = f.gt_T_world_cam @ invert_T(T_BS0)
                qx, qy, qz, qw = rotation_to_quat_xyzw(T_wb[:3, :3])
                vals = [*T_wb[:3, 3], qw, qx, qy, qz]
                stream("state_groundtruth_estimate0/data.csv",
                       "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], "
                       "q_RS_x [], q_RS_y [], q_RS_z []\n").write(
                    f"{f.t_ns}," + ",".join(repr(float(v)) for v in vals) + "\n")
            if f.imu is not None and len(f.imu):
                out = stream("imu0/data.csv", "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y "
                             "[rad s^-1],w_RS_S_z [rad s^-1],a_RS_S_x [m s^-2],a_RS_S_y "
                             "[m s^-2],a_RS_S_z [m s^-2]\n")
                for row in np.asarray(f.imu, dtype=np.float64):
                    out.write(f"{int(row[0])}," + ",".join(repr(float(v)) for v in row[1:]) + "\n")
            count += 1
    finally:
        for fh in files.values():
            fh.close()
    return count
