"""Synthetic stereo data whose geometry is known exactly, for the recording and rectify tests.

* :func:`rectified_calibration` / :func:`distorted_calibration`: an ideal pair and a raw pair
  (distortion, different intrinsics, a small rotation and y/z offset between the cameras);
* :func:`textured_pair`: a fronto-parallel plane of smooth noise seen by a rectified pair
  (right = left shifted by a whole-pixel disparity);
* :func:`render_dots`: a plane of Gaussian dots at depth ``z_m`` seen through any calibration
  (ray casting through the distortion model), whose dot centres are known in 3-D.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.transforms import invert_T, make_T, so3_exp
from edge.types import CameraIntrinsics, StereoCalibration, StereoFrame


def rectified_calibration(width: int = 160, height: int = 120, baseline: float = 0.12,
                          f: float = 100.0) -> StereoCalibration:
    cam = CameraIntrinsics(width, height, f, f, width / 2 - 0.5, height / 2 - 0.5)
    T_right_left = make_T(np.eye(3), np.array([-baseline, 0.0, 0.0]))
    return StereoCalibration(cam, cam, T_right_left, rectified=True)


def distorted_calibration(width: int = 320, height: int = 240) -> StereoCalibration:
    left = CameraIntrinsics(width, height, 210.0, 212.0, 161.0, 118.0,
                            (-0.28, 0.07, 0.0004, -0.0003, 0.0))
    right = CameraIntrinsics(width, height, 208.0, 209.5, 157.0, 122.0,
                             (-0.27, 0.065, -0.0002, 0.0005, 0.0))
    R = so3_exp(np.array([0.012, -0.02, 0.008]))
    T_right_left = make_T(R, np.array([-0.11, 0.004, -0.003]))
    T_body_left = make_T(so3_exp(np.array([0.0, 0.0, 0.3])), np.array([0.05, 0.0, 0.01]))
    return StereoCalibration(left, right, T_right_left, rectified=False, T_body_left=T_body_left)


def noise_texture(height: int, width: int, seed: int) -> NDArray[np.uint8]:
    """Smooth multi-scale noise in 0..255, rich in corners."""
    rng = np.random.default_rng(seed)
    acc = np.zeros((height, width), np.float32)
    for cells, weight in ((4, 1.0), (12, 0.7), (40, 0.5), (120, 0.3)):
        small = rng.random((max(2, height * cells // width), cells)).astype(np.float32)
        acc += weight * cv2.resize(small, (width, height), interpolation=cv2.INTER_CUBIC)
    acc -= acc.min()
    return np.asarray(np.clip(acc * (255.0 / acc.max()), 0, 255), dtype=np.uint8)


def textured_pair(width: int, height: int, seed: int, disparity: int = 6
                  ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    tex = noise_texture(height, width + disparity, seed)
    return (np.ascontiguousarray(tex[:, disparity:]), np.ascontiguousarray(tex[:, :width]))


def frames(calibration: StereoCalibration, n: int, *, seed: int = 0, t0_ns: int = 1_000_000_000,
           dt_ns: int = 50_000_000, with_truth: bool = True) -> list[StereoFrame]:
    """``n`` textured frames with poses, masks and 10 IMU samples each (when ``with_truth``)."""
    w, h = calibration.left.size
    out = []
    for i in range(n):
        left, right = textured_pair(w, h, seed + i)
        t = t0_ns + i * dt_ns
        imu = mask = pose = None
        if with_truth:
            ts = t - dt_ns + (np.arange(1, 11) * (dt_ns // 10))
            imu = np.column_stack([ts, np.sin(ts * 1e-9)[:, None] * np.arange(1, 7) / 7.0])
            yy, xx = np.mgrid[0:h, 0:w]
            mask = (xx - (10 + 3 * i)) ** 2 + (yy - h // 2) ** 2 < (h // 5) ** 2
            pose = make_T(so3_exp(np.array([0.01 * i, 0.02, -0.003 * i])),
                          np.array([0.1 * i, 0.0, 1 / 3]))
        out.append(StereoFrame(i, t, left, right, imu=imu, gt_mask=mask, gt_T_world_cam=pose))
    return out


def _plane_xy(cam: CameraIntrinsics, T_left_cam: NDArray[np.float64], z_m: float
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Where each pixel's ray meets the plane z = z_m of the left camera frame."""
    yy, xx = np.mgrid[0 : cam.height, 0 : cam.width].astype(np.float64)
    pix = np.stack([xx.ravel(), yy.ravel()], axis=1).reshape(-1, 1, 2)
    norm = cv2.undistortPoints(pix, cam.K, np.array(cam.distortion)).reshape(-1, 2)
    rays = np.column_stack([norm, np.ones(len(norm))]) @ T_left_cam[:3, :3].T
    origin = T_left_cam[:3, 3]
    s = (z_m - origin[2]) / rays[:, 2]
    pts = origin + rays * s[:, None]
    return pts[:, 0].reshape(cam.height, cam.width), pts[:, 1].reshape(cam.height, cam.width)


def render_dots(calibration: StereoCalibration, z_m: float = 2.5, spacing_m: float = 0.25,
                sigma_m: float = 0.025) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """Left and right raw images of a plane of dots at ``(k·spacing, l·spacing, z_m)``."""
    images = []
    for cam, T in ((calibration.left, np.eye(4)),
                   (calibration.right, invert_T(calibration.T_right_left))):
        X, Y = _plane_xy(cam, T, z_m)
        fx = X / spacing_m - np.round(X / spacing_m)
        fy = Y / spacing_m - np.round(Y / spacing_m)
        d2 = (fx**2 + fy**2) * spacing_m**2
        img = 30.0 + 200.0 * np.exp(-d2 / (2 * sigma_m**2))
        images.append(np.asarray(np.clip(np.round(img), 0, 255), dtype=np.uint8))
    return images[0], images[1]


def dot_centroids(image: NDArray[np.uint8], threshold: int = 90) -> NDArray[np.float64]:
    """Intensity-weighted centres ``(n, 2)`` (x, y) of the bright blobs not touching the border."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats((image > threshold).astype(np.uint8))
    h, w = image.shape
    out = []
    weights = image.astype(np.float64) - threshold
    for k in range(1, n):
        x, y, bw, bh, area = stats[k]
        if area < 12 or x == 0 or y == 0 or x + bw >= w or y + bh >= h:
            continue
        ys, xs = np.nonzero(labels == k)
        wk = weights[ys, xs]
        out.append((float((xs * wk).sum() / wk.sum()), float((ys * wk).sum() / wk.sum())))
    return np.asarray(out).reshape(-1, 2)


def row_errors(left: NDArray[np.uint8], right: NDArray[np.uint8], disparity: float
                ) -> NDArray[np.float64]:
    """Row difference of each left dot and the right dot near ``disparity`` pixels to its left."""
    cl, cr = dot_centroids(left), dot_centroids(right)
    out = []
    for x, y in cl:
        d = cr - [x - disparity, y]
        k = int(np.argmin((d**2).sum(axis=1)))
        if np.abs(d[k]).max() < 6:
            out.append(cr[k, 1] - y)
    return np.asarray(out)
