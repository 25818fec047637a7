"""Is a pixel moving in the world? Image motion that the camera's own motion cannot explain.

Between two frames ``a`` and ``b`` of one map the SLAM gives the relative pose. A static point's
image motion then lies on its epipolar line (``x_bᵀ F x_a = 0``, any depth); a moving point leaves
it. When the camera barely translates, ``F`` is ill-defined and a static point simply follows the
rotation homography ``H = K R_ba K⁻¹``. :class:`PairGeometry` picks the model the static inliers
agree with and measures, per point or per pixel, the distance (px) from what a static world would
give. Flow is Lucas–Kanade for points (the SLAM's keypoints are corners) and DIS for dense maps;
both are checked forward–backward and unreliable pixels are flagged.

**Consensus by area, not by keypoints** (:func:`static_world`). The SLAM's poses are a consensus
of its *keypoints*; an object with a corner-rich texture (a robot's bolts and dials) may hold a
third of them while covering 1 % of the image, and once it moves the monocular SLAM partly follows
it: with those poses the background looked moving and the object still (a 1280x720 recording
whose monocular run drifted 166 mm). So the static world's motion is fitted to the images
themselves: corners spread evenly over the image (one per ``spacing`` px,
:func:`cv2.goodFeaturesToTrack`), tracked by Lucas–Kanade, a fundamental matrix and a homography
by RANSAC — a compact object holds a few of those corners, the background the rest. The SLAM's
poses are the fallback when too few corners track. This model labels the harvested points (the
windows step); the refine step's dense check tries both the SLAM's poses and the fitted model
(:func:`dense_candidates`).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from training_offline.harvest import Harvest

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]

_LK = {"winSize": (15, 15), "maxLevel": 3,
       "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)}


def _skew(t: F64) -> F64:
    return np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])


@dataclass(frozen=True)
class PairGeometry:
    """The static-world motion model from frame ``a`` to frame ``b``.

    ``F`` is the fundamental matrix (``None`` when the homography model is used), ``H`` the
    rotation homography a → b.
    """

    H: F64
    F: F64 | None

    @staticmethod
    def from_poses(K: F64, T_world_a: F64, T_world_b: F64) -> PairGeometry:
        T_b_a = np.linalg.inv(T_world_b) @ T_world_a
        R, t = T_b_a[:3, :3], T_b_a[:3, 3]
        Ki = np.linalg.inv(K)
        H = K @ R @ Ki
        n = float(np.linalg.norm(t))
        F = None if n < 1e-12 else Ki.T @ _skew(t / n) @ R @ Ki
        return PairGeometry(H, F)

    def without_translation(self) -> PairGeometry:
        return PairGeometry(self.H, None)

    def residual(self, xa: F64, xb: F64) -> F64:
        """``(n,)`` px: how far ``xb`` is from where a static point seen at ``xa`` could be."""
        pa = np.c_[xa, np.ones(xa.shape[0])]
        if self.F is None:
            q = pa @ self.H.T
            with np.errstate(divide="ignore", invalid="ignore"):
                q = q[:, :2] / q[:, 2:3]
            return np.asarray(np.hypot(*(xb - q).T), np.float64)
        line = pa @ self.F.T
        pb = np.c_[xb, np.ones(xb.shape[0])]
        return np.asarray(np.abs((pb * line).sum(1)) / np.sqrt(line[:, 0] ** 2 + line[:, 1] ** 2
                                                               + 1e-18), np.float64)


def track_points(img_a: U8, img_b: U8, xy: NDArray[np.floating], fb_max: float = 0.5
                 ) -> tuple[F64, NDArray[np.bool_]]:
    """Lucas–Kanade flow of ``(n, 2)`` points a → b: positions in ``b`` and a reliability flag
    (found both ways and back within ``fb_max`` px)."""
    if xy.shape[0] == 0:
        return np.zeros((0, 2)), np.zeros(0, bool)
    p0 = xy.astype(np.float32).reshape(-1, 1, 2)
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(img_a, img_b, p0, None, **_LK)  # type: ignore[call-overload]
    p0b, st2, _ = cv2.calcOpticalFlowPyrLK(img_b, img_a, p1, None, **_LK)  # type: ignore[call-overload]
    fb = np.linalg.norm((p0b - p0).reshape(-1, 2), axis=1)
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb < fb_max)
    return p1.reshape(-1, 2).astype(np.float64), ok


def choose_model(geom: PairGeometry, img_a: U8, img_b: U8, static_xy: NDArray[np.floating],
                 max_rot_px: float = 0.6) -> PairGeometry:
    """The homography model when the static inliers follow the rotation alone (a camera that
    barely translates), else the epipolar one."""
    if geom.F is None or static_xy.shape[0] < 8:
        return geom.without_translation() if geom.F is None else geom
    xb, ok = track_points(img_a, img_b, static_xy)
    if ok.sum() < 8:
        return geom
    rot = geom.without_translation().residual(static_xy[ok].astype(np.float64), xb[ok])
    return geom.without_translation() if float(np.median(rot)) < max_rot_px else geom


#: Corners fitted per image pair, at least this many tracked for a fit (else: the SLAM's poses).
_FIT_CORNERS = 600
_FIT_MIN_TRACKED = 30
#: The homography model is taken when it explains this share of what the epipolar one explains
#: (the stricter model: a camera that barely translates, or a planar view).
_H_SHARE = 0.95


def fit_geometry(img_a: U8, img_b: U8) -> PairGeometry | None:
    """The static world's motion a → b fitted to image corners spread over the whole image (see
    the module doc): ``PairGeometry(H, None)`` when a homography explains the corners, else
    ``PairGeometry(H, F)``; None when too few corners track."""
    w = img_a.shape[1]
    scale = max(w / 1280.0, 0.5)
    spacing = max(8.0, 32.0 * w / 1280.0)
    pts = cv2.goodFeaturesToTrack(img_a, _FIT_CORNERS, 0.005, spacing, blockSize=5)
    if pts is None or len(pts) < _FIT_MIN_TRACKED:
        return None
    xa = pts.reshape(-1, 2).astype(np.float64)
    xb, ok = track_points(img_a, img_b, xa)
    if ok.sum() < _FIT_MIN_TRACKED:
        return None
    xa, xb = xa[ok], xb[ok]
    thr = 1.0 * scale
    Hm, inl_h = cv2.findHomography(xa, xb, cv2.RANSAC, thr, maxIters=2000, confidence=0.999)
    if Hm is None:
        return None
    n_h = int(inl_h.sum())
    Fm, inl_f = cv2.findFundamentalMat(xa, xb, cv2.FM_RANSAC, thr, 0.999, 2000)
    if Fm is None or Fm.shape != (3, 3) or int(inl_f.sum()) * _H_SHARE <= n_h:
        return PairGeometry(np.asarray(Hm, np.float64), None)
    return PairGeometry(np.asarray(Hm, np.float64), np.asarray(Fm, np.float64))


def dense_candidates(K: F64, T_world_a: F64, T_world_b: F64, img_a: U8, img_b: U8,
                     static_xy: NDArray[np.floating]) -> list[PairGeometry]:
    """The static-world models the refine step's dense check tries for a → b: the SLAM's
    poses (:func:`choose_model`) first, then the model fitted to the image's corners when the
    fit succeeds. Neither is right everywhere. Over the step's short gaps a free F let a car
    moving along its epipolar lines pass (a raw EuRoC twin of easy_car: propagated IoU 0.19
    with the fitted model, 0.78 with the poses); a monocular SLAM that followed a corner-rich
    robot made the background move and the robot stand still under its poses (every refined
    mask off the robot, no anchor). The refine step keeps, per frame, the model whose moving
    blob holds more of the motion-verified SLAM outliers."""
    slam = choose_model(PairGeometry.from_poses(K, T_world_a, T_world_b), img_a, img_b,
                        static_xy)
    fitted = fit_geometry(img_a, img_b)
    return [slam] if fitted is None else [slam, fitted]


def static_world(K: F64, T_world_a: F64, T_world_b: F64, img_a: U8, img_b: U8,
                 static_xy: NDArray[np.floating]) -> PairGeometry:
    """The model a static point's motion a → b follows: fitted to the images
    (:func:`fit_geometry`), or from the SLAM's poses when that fit is impossible
    (:func:`choose_model` with the SLAM's inliers ``static_xy``)."""
    fitted = fit_geometry(img_a, img_b)
    if fitted is not None:
        return fitted
    return choose_model(PairGeometry.from_poses(K, T_world_a, T_world_b), img_a, img_b,
                        static_xy)


def point_motion(geom: PairGeometry, img_a: U8, img_b: U8, xy: NDArray[np.floating]
                 ) -> tuple[F64, NDArray[np.bool_]]:
    """``(n,)`` px residual of each point's motion a → b, and where it could be measured."""
    xb, ok = track_points(img_a, img_b, xy)
    res = np.full(xy.shape[0], np.nan)
    if ok.any():
        res[ok] = geom.residual(xy[ok].astype(np.float64), xb[ok])
    return res, ok


_DIS = threading.local()


def _dis() -> Any:
    """One DIS flow object per thread (OpenCV's "medium" preset; the object is not shared
    between the mask steps' worker threads)."""
    d = getattr(_DIS, "flow", None)
    if d is None:
        d = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)  # type: ignore[attr-defined]
        _DIS.flow = d
    return d


def dense_flow(img_a: U8, img_b: U8, fb_max: float = 0.7, texture_quantile: float = 0.5,
               offset: tuple[int, int] = (0, 0)) -> tuple[F64, F64, NDArray[np.bool_]]:
    """Dense flow a → b as point pairs: ``xa``, ``xb`` (``(h*w, 2)`` px, full-image
    coordinates) and their reliability (``(h, w)``): consistent forward–backward within
    ``fb_max`` px, and the pixel has texture (the structure tensor's smaller eigenvalue above
    its ``texture_quantile`` over the image: flat regions give flow that only the regulariser
    made). ``img_a``/``img_b`` may be the same crop of two frames, its top-left corner at
    ``offset`` in the full image."""
    h, w = img_a.shape
    f = _dis().calc(img_a, img_b, None)
    fb = _dis().calc(img_b, img_a, None)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    mx, my = xs + f[..., 0], ys + f[..., 1]
    back = cv2.remap(fb, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    fb_err = np.hypot(f[..., 0] + back[..., 0], f[..., 1] + back[..., 1])
    texture = np.asarray(cv2.cornerMinEigenVal(img_a, 5, ksize=3))
    reliable = (fb_err < fb_max) & (texture > max(float(np.quantile(texture, texture_quantile)),
                                                  1e-9))
    reliable &= (mx >= 0) & (mx < w) & (my >= 0) & (my < h)
    o = np.array(offset, np.float64)
    xa = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float64) + o
    xb = np.stack([mx.ravel(), my.ravel()], 1).astype(np.float64) + o
    return xa, xb, reliable


def dense_motion(geom: PairGeometry, img_a: U8, img_b: U8, fb_max: float = 0.7,
                 texture_quantile: float = 0.5, offset: tuple[int, int] = (0, 0)
                 ) -> tuple[F64, NDArray[np.bool_]]:
    """Per-pixel residual map (px, ``(h, w)``) of frame ``a`` under ``geom`` and its
    reliability (:func:`dense_flow`)."""
    xa, xb, reliable = dense_flow(img_a, img_b, fb_max, texture_quantile, offset)
    return geom.residual(xa, xb).reshape(reliable.shape), reliable


def flow(img_a: U8, img_b: U8) -> NDArray[np.float32]:
    """Dense DIS flow a → b, ``(h, w, 2)`` float32."""
    return np.asarray(_dis().calc(img_a, img_b, None), np.float32)


def label_motion(h: Harvest, images: Callable[[int], U8], gap: int, min_px: float
                 ) -> NDArray[np.bool_]:
    """``(len(h.xy),)`` bool: the harvested point moves in the world (its image motion to the
    frame ``gap`` later — earlier at the end — is more than ``min_px`` from a static world's).
    Points whose motion cannot be measured, or on untracked frames, are False."""
    out = np.zeros(h.xy.shape[0], bool)
    tracked = h.tracked()
    n = len(h)
    for i in range(n):
        xy, inl = h.points(i)
        if xy.shape[0] == 0 or not tracked[i]:
            continue
        j = i + gap if i + gap < n else i - gap
        if j < 0 or not tracked[j] or h.map_id[j] != h.map_id[i]:
            continue
        a, b = images(i), images(j)
        geom = static_world(h.K, h.T_world_cam[i], h.T_world_cam[j], a, b, xy[inl])
        res, ok = point_motion(geom, a, b, xy)
        off = int(h.offsets[i])
        out[off:off + xy.shape[0]] = ok & (res > min_px)
    return out
