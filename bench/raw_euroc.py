"""A rectified recording turned into a *raw* EuRoC folder: distorted, unrectified images.

    python -m bench.raw_euroc REC OUT [--k1 -0.28 --k2 0.07 --tilt-deg 1.0]

Real EuRoC folders hold what the cameras saw: radial-tangential distortion, and two cameras
whose axes are not parallel; the readers must apply the calibration (``sensor.yaml``). The
project's rendered recordings are rectified already, so this makes a raw twin of one, to check
that path end to end (runtime and trainer): each camera becomes the rectified one turned by a
small rotation, with distortion and a longer focal length (its corners must see inside the
rendered view); each raw pixel samples the rectified image where its ray falls
(``cv2.undistortPoints``), the ground-truth mask too (nearest), and the ground-truth pose is the
raw left camera's. The rectification the reader computes from these files differs from the
original one only by its choice of the new camera matrix.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.errors import EdgeError
from edge.record.euroc_writer import write_euroc
from edge.sources.replay import open_replay
from edge.transforms import invert_T, make_T, so3_exp
from edge.types import CameraIntrinsics, StereoCalibration, StereoFrame

F64 = NDArray[np.float64]


def _rect_maps(K_rect: F64, K_raw: F64, dist: tuple[float, ...], R_raw_rect: F64,
               size: tuple[int, int]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """For every raw pixel, where its ray falls in the rectified image."""
    w, h = size
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    pts = np.stack([xs.ravel(), ys.ravel()], 1).reshape(-1, 1, 2)
    # raw pixel -> undistorted ray in the raw camera -> rotated into the rectified camera
    rect = cv2.undistortPoints(pts, K_raw, np.asarray(dist), R=R_raw_rect.T, P=K_rect)
    m = rect.reshape(h, w, 2).astype(np.float32)
    return np.ascontiguousarray(m[..., 0]), np.ascontiguousarray(m[..., 1])


def raw_twin(rec: Path, out: Path, k1: float = -0.28, k2: float = 0.07,
             tilt_deg: float = 1.0) -> int:
    """Write the raw EuRoC twin of rectified recording ``rec`` into ``out``; the frame count."""
    with open_replay(rec) as src:
        cal = src.calibration
        if not cal.rectified:
            raise EdgeError(f"{rec}: already unrectified; the raw twin is made from a "
                            "rectified recording")
        c = cal.left
        w, h = c.width, c.height
        K = np.array([[c.fx, 0, c.cx], [0, c.fy, c.cy], [0, 0, 1]], np.float64)
        b = cal.baseline_m
        a = np.deg2rad(tilt_deg)
        R_l = so3_exp(np.array([0.3 * a, -0.6 * a, 0.2 * a]))  # X_rawL = R_l X_rectL
        R_r = so3_exp(np.array([-0.2 * a, 0.5 * a, -0.3 * a]))
        # the raw cameras: a slightly different focal length and centre each, distorted, and a
        # longer focal length, so that even the raw image's corners see inside the rendered view
        zoom = 1.0 + 1.3 * abs(k1) + 1.0 * abs(k2)
        left = CameraIntrinsics(w, h, c.fx * zoom * 1.01, c.fy * zoom * 1.012, c.cx + 3.0,
                                c.cy - 2.0, (k1, k2, 0.0004, -0.0003, 0.0))
        right = CameraIntrinsics(w, h, c.fx * zoom * 0.995, c.fy * zoom * 0.996, c.cx - 2.0,
                                 c.cy + 3.0, (k1 * 0.97, k2 * 0.95, -0.0002, 0.0005, 0.0))
        t = np.array([-b, 0.0, 0.0])
        T_right_left = make_T(R_r @ R_l.T, R_r @ t)
        raw_cal = StereoCalibration(left, right, T_right_left, rectified=False,
                                    T_body_left=cal.T_body_left)

        def K_of(ci: CameraIntrinsics) -> F64:
            return np.array([[ci.fx, 0, ci.cx], [0, ci.fy, ci.cy], [0, 0, 1]], np.float64)

        ml = _rect_maps(K, K_of(left), left.distortion, R_l, (w, h))
        mr = _rect_maps(K, K_of(right), right.distortion, R_r, (w, h))
        T_rawL_rectL = make_T(R_l, np.zeros(3))

        def frames() -> Iterator[StereoFrame]:
            for f in src:
                mask = None
                if f.gt_mask is not None:
                    mask = cv2.remap(f.gt_mask.astype(np.uint8), *ml, cv2.INTER_NEAREST) > 0
                pose = None
                if f.gt_T_world_cam is not None:
                    pose = f.gt_T_world_cam @ invert_T(T_rawL_rectL)
                yield StereoFrame(
                    f.index, f.t_ns,
                    np.asarray(cv2.remap(f.left, *ml, cv2.INTER_LINEAR), np.uint8),
                    np.asarray(cv2.remap(f.right, *mr, cv2.INTER_LINEAR), np.uint8),
                    imu=f.imu, gt_mask=mask, gt_T_world_cam=pose)

        return write_euroc(out, frames(), raw_cal,
                           rate_hz=float(getattr(src, "rate_hz", None) or 20.0))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.raw_euroc",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--k1", type=float, default=-0.28)
    ap.add_argument("--k2", type=float, default=0.07)
    ap.add_argument("--tilt-deg", type=float, default=1.0)
    a = ap.parse_args(argv)
    try:
        n = raw_twin(a.recording, a.out, a.k1, a.k2, a.tilt_deg)
    except EdgeError as e:
        print(f"raw_euroc: error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {a.out} ({n} frames, raw EuRoC: distorted, unrectified)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
