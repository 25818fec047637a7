"""New map points from two keyframes: descriptor match along epipolar lines, then DLT.

Only keypoints without a map point take part. For each keypoint of the first keyframe the 8
nearest descriptors of the second are candidates; the best one within ``TH_LOW`` that lies
within ``sqrt(3.84) * sigma`` of its epipolar line wins. A triangulated point is kept when the
rays have parallax, it lies in front of both cameras, it reprojects within the chi-square
threshold (5.991 mono, 7.815 stereo) in both, and its distances agree with the pyramid levels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.features.types import LEVEL_SCALE, LEVEL_SIGMA2, SCALE_FACTOR
from edge.slam.geometry import fundamental_from_poses, transform_points, triangulate_dlt
from edge.slam.keyframe import KeyFrame
from edge.slam.matching import TH_LOW, best_unique
from edge.slam.optimizer import CHI2_MONO, CHI2_STEREO

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: Rays closer than this in angle (cosine) have too little parallax to triangulate.
MAX_COS_PARALLAX: float = 0.9998


@dataclass(frozen=True)
class NewPoints:
    """``m`` triangulated points ``xyz (m, 3)`` seen by keypoints ``kp1``/``kp2`` ``(m,)``."""

    xyz: F64
    kp1: I64
    kp2: I64


def _reprojection_ok(kf: KeyFrame, kps: I64, X: F64) -> NDArray[np.bool_]:
    cam = kf.camera
    Xc = transform_points(kf.T_cam_world, X)
    z = Xc[:, 2]
    ok = z > 1e-6
    zs = np.where(ok, z, 1.0)
    u = cam.fx * Xc[:, 0] / zs + cam.cx
    v = cam.fy * Xc[:, 1] / zs + cam.cy
    uv = kf.uv[kps]
    e2 = (uv[:, 0] - u) ** 2 + (uv[:, 1] - v) ** 2
    ur = kf.u_right[kps]
    stereo = np.isfinite(ur)
    e2_st = e2 + np.where(stereo, (ur - (u - cam.bf / zs)) ** 2, 0.0)
    sig2 = LEVEL_SIGMA2[kf.keypoints.octave[kps]]
    th = np.where(stereo, CHI2_STEREO, CHI2_MONO)
    return ok & (np.where(stereo, e2_st, e2) <= th * sig2)


def triangulate_keyframes(kf1: KeyFrame, kf2: KeyFrame, max_candidates: int = 8) -> NewPoints:
    """Points from keypoints of ``kf1`` and ``kf2`` that have no map point yet."""
    empty = NewPoints(np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64))
    free1 = np.flatnonzero(kf1.point_rows < 0)
    free2 = np.flatnonzero(kf2.point_rows < 0)
    if free1.shape[0] == 0 or free2.shape[0] < 2:
        return empty
    k = min(max_candidates, free2.shape[0])
    d, idx = cv2.batchDistance(
        np.ascontiguousarray(kf1.keypoints.descriptors[free1]),
        np.ascontiguousarray(kf2.keypoints.descriptors[free2]),
        cv2.CV_32S, normType=cv2.NORM_HAMMING, K=k,
    )
    qi = np.repeat(np.arange(free1.shape[0]), k)
    kj = idx.reshape(-1).astype(np.int64)
    dd = d.reshape(-1).astype(np.int64)
    keep = (kj >= 0) & (dd <= TH_LOW)
    qi, kj, dd = qi[keep], kj[keep], dd[keep]
    if qi.shape[0] == 0:
        return empty
    i1, i2 = free1[qi], free2[kj]
    K = kf1.camera.K
    F = fundamental_from_poses(kf1.T_cam_world, kf2.T_cam_world, K)
    x1 = np.c_[kf1.uv[i1], np.ones(i1.shape[0])]
    x2 = np.c_[kf2.uv[i2], np.ones(i2.shape[0])]
    lines = x1 @ F.T
    num = np.einsum("ij,ij->i", lines, x2)
    den = lines[:, 0] ** 2 + lines[:, 1] ** 2
    epi2 = num * num / np.maximum(den, 1e-12)
    keep = epi2 < 3.84 * LEVEL_SIGMA2[kf2.keypoints.octave[i2]]
    m = best_unique(qi[keep], kj[keep], dd[keep], TH_LOW, 1.0)
    if len(m) == 0:
        return empty
    i1, i2 = free1[m.query], free2[m.train]
    P1 = K @ kf1.T_cam_world[:3]
    P2 = K @ kf2.T_cam_world[:3]
    X = triangulate_dlt(P1, P2, kf1.uv[i1], kf2.uv[i2])
    ok = np.all(np.isfinite(X), axis=1)
    X = np.where(ok[:, None], X, 0.0)
    r1 = X - kf1.center
    r2 = X - kf2.center
    n1 = np.linalg.norm(r1, axis=1)
    n2 = np.linalg.norm(r2, axis=1)
    cos = np.einsum("ij,ij->i", r1, r2) / np.maximum(n1 * n2, 1e-12)
    ok &= (cos < MAX_COS_PARALLAX) & (cos > 0)
    ok &= _reprojection_ok(kf1, i1, X) & _reprojection_ok(kf2, i2, X)
    ratio_dist = n2 / np.maximum(n1, 1e-12)
    ratio_oct = LEVEL_SCALE[kf1.keypoints.octave[i1]] / LEVEL_SCALE[kf2.keypoints.octave[i2]]
    factor = 1.5 * SCALE_FACTOR
    ok &= (ratio_dist * factor >= ratio_oct) & (ratio_dist / factor <= ratio_oct)
    return NewPoints(X[ok], i1[ok].astype(np.int64), i2[ok].astype(np.int64))
