"""``--mask lk``: the geometric baseline of the paper's tables (its L-K footnote).

A simplified version of Cheng et al.'s optical-flow method, as the paper describes it: compensate
the camera's rotation with the homography ``H = K R K^-1``, measure the Lucas-Kanade optical flow,
and mark as dynamic every pixel whose residual displacement exceeds 2 px.

Per frame ``k`` (rectified left images):

1. points on a regular grid of the current image (``grid_px`` apart) are tracked back into frame
   ``k - 1`` with pyramidal L-K (``cv2.calcOpticalFlowPyrLK``); points L-K loses are "unknown"
   and count as static;
2. the rotation ``R`` between the two frames is estimated from those tracks alone (RANSAC over
   pairs of bearing vectors, then a least-squares fit on the inliers): the *dominant* motion;
3. the residual of a point is the distance between where it was tracked to and where ``H = K R
   K^-1`` sends it; a residual above ``threshold_px`` marks the point's grid cell dynamic.

Warping frame ``k - 1`` by ``H`` and measuring the flow between the warped image and frame ``k``
gives the same residual to first order; measuring first and subtracting ``H``'s displacement
needs one L-K pass instead of two. The rotation comes from the flow, not from the SLAM, so the
baseline sees the same images the network sees and nothing else.

What it cannot do, by construction: when a moving object fills most of the image (a consensus
inversion), the dominant motion is the object's, the object's points fit ``H`` and the static
background is marked instead. The baseline is here so that the tables show this. Camera
translation also shows as residual flow on near surfaces (no depth is used).

The first frame has no predecessor: its mask is ``None`` (nothing dynamic).
"""

from __future__ import annotations

import logging

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.types import BoolMask, GrayImage, RectifiedCamera, StereoFrame

log = logging.getLogger(__name__)

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]


def kabsch(a: F64, b: F64) -> F64:
    """Rotation ``R`` minimising ``sum |b_i - R a_i|^2`` (unit vectors ``a``, ``b``: ``(n, 3)``)."""
    u, _, vt = np.linalg.svd(b.T @ a)
    d = np.sign(np.linalg.det(u @ vt))
    return np.asarray(u @ np.diag([1.0, 1.0, d]) @ vt, dtype=np.float64)


def _kabsch_many(a: F64, b: F64) -> F64:
    """Batched :func:`kabsch`: ``a``, ``b`` ``(m, k, 3)`` -> ``(m, 3, 3)``."""
    u, _, vt = np.linalg.svd(np.einsum("mki,mkj->mij", b, a))
    d = np.sign(np.linalg.det(u @ vt))
    s = np.ones((a.shape[0], 3))
    s[:, 2] = d
    return np.asarray((u * s[:, None, :]) @ vt, dtype=np.float64)


class LucasKanadeMask:
    """Rotation-compensated L-K flow masks (see the module docstring).

    Args:
        camera: the rectified camera (``fx, fy, cx, cy`` of the left image).
        threshold_px: residual displacement above which a point is dynamic (the paper: 2 px).
        grid_px: spacing of the tracked points; ``None``: 12 px at 752 wide, scaled with the width.
        ransac_iters: rotation hypotheses tried (each from two tracks).
        seed: seed of the hypotheses' sampling (runs are reproducible).
    """

    model_id = "lk"

    def __init__(self, camera: RectifiedCamera, threshold_px: float = 2.0,
                 grid_px: int | None = None, ransac_iters: int = 64, seed: int = 0) -> None:
        self.camera = camera
        self.threshold_px = threshold_px
        self.grid_px = grid_px if grid_px is not None else max(4, round(12 * camera.width / 752))
        self.ransac_iters = ransac_iters
        self._rng = np.random.default_rng(seed)
        self._prev: GrayImage | None = None
        self._grid: F32 | None = None
        self._cells: tuple[int, int] = (0, 0)
        #: Rotation angle (degrees) between the last two frames, as estimated (for the tests).
        self.last_rotation_deg = 0.0

    def _points(self, h: int, w: int) -> F32:
        if self._grid is None:
            g = self.grid_px
            rows, cols = h // g, w // g
            ys, xs = np.mgrid[0:rows, 0:cols]
            pts = np.stack([xs * g + (g - 1) / 2, ys * g + (g - 1) / 2], axis=-1)
            self._grid = pts.reshape(-1, 1, 2).astype(np.float32)
            self._cells = (rows, cols)
        return self._grid

    def _bearings(self, xy: NDArray[np.floating]) -> F64:
        c = self.camera
        b = np.empty((xy.shape[0], 3))
        b[:, 0] = (xy[:, 0] - c.cx) / c.fx
        b[:, 1] = (xy[:, 1] - c.cy) / c.fy
        b[:, 2] = 1.0
        return np.asarray(b / np.linalg.norm(b, axis=1, keepdims=True), dtype=np.float64)

    def _project(self, b: F64) -> F64:
        c = self.camera
        z = np.where(np.abs(b[..., 2]) > 1e-9, b[..., 2], 1e-9)
        return np.stack([c.fx * b[..., 0] / z + c.cx, c.fy * b[..., 1] / z + c.cy], axis=-1)

    def rotation(self, cur_xy: F64, prev_xy: F64) -> F64:
        """The dominant rotation ``R`` with ``bearing(prev) = R bearing(cur)`` (RANSAC + fit)."""
        a, b = self._bearings(cur_xy), self._bearings(prev_xy)
        n = a.shape[0]
        if n < 2:
            return np.eye(3)
        idx = self._rng.integers(0, n, size=(self.ransac_iters, 2))
        Rs = _kabsch_many(a[idx], b[idx])
        sub = np.arange(n) if n <= 600 else self._rng.choice(n, 600, replace=False)
        pred = self._project(np.einsum("mij,nj->mni", Rs, a[sub]))
        err = np.linalg.norm(pred - prev_xy[sub][None], axis=-1)
        best = int(np.argmax((err < self.threshold_px).sum(axis=1)))
        R = Rs[best]
        for _ in range(2):  # refit on the inliers of the current estimate
            res = np.linalg.norm(self._project(a @ R.T) - prev_xy, axis=1)
            inl = res < self.threshold_px
            if inl.sum() < 3:
                break
            R = kabsch(a[inl], b[inl])
        return R

    def mask_for(self, frame: StereoFrame) -> BoolMask | None:
        """Bool ``(h, w)`` mask of ``frame.left`` (True = residual flow > threshold), ``None``
        on the first frame."""
        img = frame.left
        prev, self._prev = self._prev, img
        if prev is None or prev.shape != img.shape:
            return None
        h, w = img.shape
        pts = self._points(h, w)
        back, status, _ = cv2.calcOpticalFlowPyrLK(
            img, prev, pts, None, winSize=(11, 11), maxLevel=3,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 0.03),
            minEigThreshold=1e-3,
        )
        ok = status.reshape(-1).astype(bool)
        cur_xy = pts.reshape(-1, 2).astype(np.float64)
        prev_xy = back.reshape(-1, 2).astype(np.float64)
        dynamic = np.zeros(cur_xy.shape[0], dtype=bool)
        if ok.sum() >= 2:
            R = self.rotation(cur_xy[ok], prev_xy[ok])
            self.last_rotation_deg = float(np.degrees(np.arccos(
                np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))
            pred = self._project(self._bearings(cur_xy[ok]) @ R.T)
            dynamic[ok] = np.linalg.norm(pred - prev_xy[ok], axis=1) > self.threshold_px
        rows, cols = self._cells
        g = self.grid_px
        cells = dynamic.reshape(rows, cols).astype(np.uint8)
        mask = np.zeros((h, w), dtype=bool)
        mask[: rows * g, : cols * g] = np.repeat(np.repeat(cells, g, axis=0), g, axis=1) > 0
        return mask
