"""Monocular initialisation: the first map from two views, up to an arbitrary scale.

The first frame with enough keypoints becomes the reference; each later frame is matched to
it (descriptors, within a window around each reference keypoint). With enough matches both
an essential matrix and a homography are fitted (OpenCV RANSAC) and scored like ORB-SLAM2
(symmetric transfer errors, ``S = sum(th - d^2)`` over inliers); the homography is chosen when
``S_H / (S_H + S_E) > 0.45`` (planar or low-parallax scenes), else the essential matrix. The
chosen motion is decomposed, the matches triangulated and checked (in front of both cameras,
reprojection within the chi-square threshold, parallax). The two keyframes and their points
are refined by bundle adjustment and the map is scaled so the median depth in the first
keyframe is 1.

One rule ORB-SLAM2 does not have: a map is made only when **the camera moved**: the median
displacement of all matches is at least half the minimum parallax, in pixels, *and* at most
:data:`MAX_UNMOVED_SHARE` of the matches did not move (see :data:`UNMOVED_PX`).
With a still camera, features on a moving object that a mask missed can alone give an essential
matrix with enough parallax, and the SLAM then starts a map that follows the object (a false
start). The static background says the camera has not moved: its matches do not move at all.
The median alone is outvoted when the missed part of the object carries more matches than the
background it hides (the dragon's wing close up in staticcam_dragon); a camera that moved enough
for a map leaves almost no match in place (only points at infinity or at the focus of
expansion), so a sizeable share of matches that did not move is the still camera's signature.
The reference frame is kept while the camera is still.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from edge.slam.bundle_adjustment import BAProblem, solve_schur
from edge.slam.frame import Frame
from edge.slam.geometry import transform_points, triangulate_dlt
from edge.slam.keyframe import KeyFrame
from edge.slam.map import Map
from edge.slam.matching import TH_LOW, KeypointGrid, Matches, best_unique, hamming
from edge.transforms import make_T

log = logging.getLogger(__name__)

F64 = NDArray[np.float64]

#: Chi-square thresholds used by the model scores (1 px sigma): 1 and 2 degrees of freedom.
_TH_LINE = 3.841
_TH_POINT = 5.991


@dataclass(frozen=True)
class TwoViewResult:
    """Motion ``T21`` (camera 1 -> camera 2, unit translation), which model, the triangulated
    points ``xyz (m, 3)`` in camera 1 and the match indices ``(m,)`` they come from."""

    T21: F64
    model: str
    xyz: F64
    match_index: NDArray[np.intp]
    parallax_deg: float


def match_in_window(f1: Frame, f2: Frame, window_px: float = 100.0) -> Matches:
    """Keypoints of ``f1`` (query) matched to ``f2`` (train) within a square window."""
    cam = f2.camera
    grid = KeypointGrid(f2.uv, cam.width, cam.height, cell_px=32.0)
    qi, ki = grid.pairs_within(f1.uv, np.full(len(f1), window_px))
    keep = np.abs(f1.keypoints.octave[qi] - f2.keypoints.octave[ki]) <= 1
    qi, ki = qi[keep], ki[keep]
    d = hamming(f1.keypoints.descriptors[qi], f2.keypoints.descriptors[ki])
    return best_unique(qi, ki, d, TH_LOW, 0.9)


def _score_h(H: F64, p1: F64, p2: F64) -> tuple[float, NDArray[np.bool_]]:
    def transfer(M: F64, a: F64, b: F64) -> F64:
        ah = np.c_[a, np.ones(a.shape[0])] @ M.T
        proj = ah[:, :2] / ah[:, 2:3]
        return np.sum((proj - b) ** 2, axis=1)

    d21 = transfer(H, p1, p2)
    d12 = transfer(np.asarray(np.linalg.inv(H), np.float64), p2, p1)
    ok = (d21 < _TH_POINT) & (d12 < _TH_POINT)
    score = np.where(d21 < _TH_POINT, _TH_POINT - d21, 0) + np.where(
        d12 < _TH_POINT, _TH_POINT - d12, 0)
    return float(score.sum()), ok


def _score_f(F: F64, p1: F64, p2: F64) -> tuple[float, NDArray[np.bool_]]:
    x1 = np.c_[p1, np.ones(p1.shape[0])]
    x2 = np.c_[p2, np.ones(p2.shape[0])]
    l2 = x1 @ F.T
    l1 = x2 @ F
    num = np.einsum("ij,ij->i", x2, l2) ** 2
    d2 = num / np.maximum(l2[:, 0] ** 2 + l2[:, 1] ** 2, 1e-12)
    d1 = num / np.maximum(l1[:, 0] ** 2 + l1[:, 1] ** 2, 1e-12)
    ok = (d1 < _TH_LINE) & (d2 < _TH_LINE)
    score = np.where(d2 < _TH_LINE, _TH_POINT - d2, 0) + np.where(d1 < _TH_LINE, _TH_POINT - d1, 0)
    return float(score.sum()), ok


def _check_motion(
    R: F64, t: F64, K: F64, *, p1: F64, p2: F64, cand: NDArray[np.bool_]
) -> tuple[int, F64, NDArray[np.bool_], float]:
    """Triangulate candidates for motion ``(R, t)``; count good points, return them."""
    P1 = K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = K @ np.hstack([R, t.reshape(3, 1)])
    X = triangulate_dlt(P1, P2, p1, p2)
    good = cand & np.all(np.isfinite(X), axis=1)
    X = np.where(good[:, None], X, 0.0)
    z1 = X[:, 2]
    X2 = X @ R.T + t.reshape(3)
    z2 = X2[:, 2]
    good &= (z1 > 0) & (z2 > 0)
    zs1 = np.where(z1 > 0, z1, 1.0)
    zs2 = np.where(z2 > 0, z2, 1.0)
    u1 = (X[:, :2] / zs1[:, None]) @ K[:2, :2].T + K[:2, 2]
    u2 = (X2[:, :2] / zs2[:, None]) @ K[:2, :2].T + K[:2, 2]
    good &= (np.sum((u1 - p1) ** 2, axis=1) < 4 * _TH_POINT) & (
        np.sum((u2 - p2) ** 2, axis=1) < 4 * _TH_POINT)
    c2 = -R.T @ t.reshape(3)
    r1 = X
    r2 = X - c2
    cos = np.einsum("ij,ij->i", r1, r2) / np.maximum(
        np.linalg.norm(r1, axis=1) * np.linalg.norm(r2, axis=1), 1e-12)
    n = int(good.sum())
    parallax = 0.0
    if n:
        srt = np.sort(np.degrees(np.arccos(np.clip(cos[good], -1, 1))))
        parallax = float(srt[min(50, n - 1)])
    return n, X, good, parallax


#: Smallest accepted parallax (degrees) of the 50th-smallest-parallax triangulated point. ORB-SLAM2
#: uses 1.0; with the map refined by BA right after, 0.5 initialises 3-6x sooner on the easy_*
#: samples (frames 5-9 instead of 6-31) at the same accuracy (ATE Sim3 7-9 mm): BENCHMARKS.md.
MIN_PARALLAX_DEG = 0.5


#: A match displaced by less than this many pixels, and by less than :data:`UNMOVED_OF_MEDIAN`
#: of the median displacement, did not move. The first bound lets one pixel of keypoint jitter
#: (a level-0 corner lands on whole pixels; a noisy image moves it by one, diagonally 1.41) count
#: as still; the second keeps that jitter from counting when the whole image moved only 2-3 px
#: (a camera starting slowly), where a 1-px move is a real one.
UNMOVED_PX = 1.5
UNMOVED_OF_MEDIAN = 0.25
#: Largest share of the matches that did not move when the camera moved. Measured where a map was
#: made from a moving camera (every sample and long sequence, clean and noisy, 752x480 and
#: 1280x720, raw EuRoC, the 1500-frame path; learned mask and none): at most 0.09; with a still
#: camera and a moving object 0.15-0.39 (BENCHMARKS.md, "the still-camera gate").
MAX_UNMOVED_SHARE = 0.12


def camera_moved(p1: F64, p2: F64, fx: float,
                 min_parallax_deg: float = MIN_PARALLAX_DEG) -> bool:
    """Whether the matches ``p1 -> p2`` say the camera moved enough for a map: their median
    displacement is at least half of ``min_parallax_deg`` in pixels (``fx * tan``), and no more
    than :data:`MAX_UNMOVED_SHARE` of them did not move (a still background behind a moving
    object; see :data:`UNMOVED_PX`)."""
    if p1.shape[0] == 0:
        return False
    d = np.linalg.norm(p2 - p1, axis=1)
    median = float(np.median(d))
    if median < 0.5 * fx * float(np.tan(np.radians(min_parallax_deg))):
        return False
    unmoved = d < min(UNMOVED_PX, UNMOVED_OF_MEDIAN * median)
    return float(np.mean(unmoved)) <= MAX_UNMOVED_SHARE


def reconstruct_two_view(p1: F64, p2: F64, K: F64, min_points: int = 50,
                         min_parallax_deg: float = MIN_PARALLAX_DEG) -> TwoViewResult | None:
    """Relative motion and points from ``n`` pixel correspondences ``p1``, ``p2`` ``(n, 2)``."""
    if p1.shape[0] < 8:
        return None
    try:
        E, _ = cv2.findEssentialMat(p1, p2, K, method=cv2.RANSAC, prob=0.999, threshold=1.0)
        H_raw, _ = cv2.findHomography(p1, p2, cv2.RANSAC, 2.0)
    except cv2.error as exc:  # degenerate input (e.g. no motion at all)
        log.debug("two-view model fit failed: %s", str(exc).splitlines()[-1])
        return None
    if E is None or E.shape != (3, 3) or H_raw is None:
        return None
    H = np.asarray(H_raw, np.float64)
    Kinv = np.linalg.inv(K)
    F = Kinv.T @ E @ Kinv
    s_h, ok_h = _score_h(H, p1, p2)
    s_f, ok_f = _score_f(F, p1, p2)
    ratio = s_h / max(s_h + s_f, 1e-12)
    candidates: list[tuple[F64, F64, NDArray[np.bool_]]] = []
    if ratio > 0.45:
        model = "homography"
        _, Rs, ts, _ = cv2.decomposeHomographyMat(H, K)
        for R, t in zip(Rs, ts, strict=True):
            tn = np.asarray(t, np.float64).reshape(3) / max(float(np.linalg.norm(t)), 1e-12)
            candidates.append((np.asarray(R, np.float64), tn, ok_h))
    else:
        model = "essential"
        R1, R2, t_raw = cv2.decomposeEssentialMat(E)
        t_e = np.asarray(t_raw, np.float64).reshape(3)
        for R in (R1, R2):
            for s in (1.0, -1.0):
                candidates.append((np.asarray(R, np.float64), s * t_e, ok_f))
    results = [(_check_motion(R, t, K, p1=p1, p2=p2, cand=c), R, t) for R, t, c in candidates]
    results.sort(key=lambda r: -r[0][0])
    (n_best, X, good, parallax), R, t = results[0]
    n_second = results[1][0][0] if len(results) > 1 else 0
    if n_best < min_points or n_second > 0.7 * n_best or parallax < min_parallax_deg:
        log.debug("two-view %s rejected: %d good (second %d), parallax %.2f deg", model,
                  n_best, n_second, parallax)
        return None
    return TwoViewResult(make_T(R, t), model, X[good], np.flatnonzero(good), parallax)


class MonocularInitializer:
    """The ``Initializer`` of monocular mode (see the module docstring)."""

    def __init__(self, min_keypoints: int = 100, min_matches: int = 100) -> None:
        self.min_keypoints = min_keypoints
        self.min_matches = min_matches
        self.reference: Frame | None = None
        self.last_model: str | None = None

    def set_anchor(self, T_cam_world: F64 | None) -> None:
        """Monocular maps have their own scale: a new map starts from scratch."""
        self.reference = None

    def try_initialize(self, frame: Frame, slam_map: Map) -> KeyFrame | None:
        if len(frame) < self.min_keypoints:
            return None
        ref = self.reference
        if ref is None:
            self.reference = frame
            return None
        m = match_in_window(ref, frame)
        if len(m) < self.min_matches:
            self.reference = frame
            return None
        p1 = ref.uv[m.query]
        p2 = frame.uv[m.train]
        if not camera_moved(p1, p2, float(frame.camera.K[0, 0])):
            return None  # the camera is (still) still: keep the reference and wait
        res = reconstruct_two_view(p1, p2, frame.camera.K)
        if res is None:
            return None
        self.last_model = res.model
        return self._build_map(ref, frame, m, res, slam_map)

    def _build_map(
        self, ref: Frame, cur: Frame, m: Matches, res: TwoViewResult, slam_map: Map
    ) -> KeyFrame | None:
        i1 = m.query[res.match_index]
        i2 = m.train[res.match_index]
        ref.T_cam_world = np.eye(4)
        cur.T_cam_world = res.T21.copy()
        # refine the two views and the points (first view fixed)
        problem = BAProblem(
            poses=np.array([ref.T_cam_world, cur.T_cam_world]),
            fixed=np.array([True, False]),
            xyz=res.xyz,
            obs_pose=np.r_[np.zeros(i1.shape[0], np.int64), np.ones(i2.shape[0], np.int64)],
            obs_point=np.r_[np.arange(i1.shape[0]), np.arange(i2.shape[0])].astype(np.int64),
            uv=np.vstack([ref.uv[i1], cur.uv[i2]]),
            u_right=np.full(2 * i1.shape[0], np.nan),
            inv_sigma2=np.r_[ref.inv_sigma2[i1], cur.inv_sigma2[i2]],
        )
        ba = solve_schur(problem, cur.camera, iterations=(10, 10))
        ok = ba.inlier[: i1.shape[0]] & ba.inlier[i1.shape[0]:]
        if int(ok.sum()) < self.min_matches // 2:
            return None
        xyz = ba.xyz[ok]
        depth = transform_points(ba.poses[0], xyz)[:, 2]
        median = float(np.median(depth))
        if median <= 0:
            return None
        scale = 1.0 / median
        T2 = ba.poses[1].copy()
        T2[:3, 3] *= scale
        ref.T_cam_world = np.eye(4)
        cur.T_cam_world = T2
        kf1 = KeyFrame.from_frame(slam_map.new_keyframe_id(), ref)
        kf2 = KeyFrame.from_frame(slam_map.new_keyframe_id(), cur)
        kf1.point_rows[:] = -1
        kf2.point_rows[:] = -1
        slam_map.add_keyframe(kf1)
        slam_map.add_keyframe(kf2)
        rows = slam_map.create_points(kf1, i1[ok], xyz * scale)
        for r, k in zip(rows.tolist(), i2[ok].tolist(), strict=True):
            slam_map.add_observation(r, kf2, k)
        slam_map.update_point_stats(rows)
        slam_map.update_covisibility(kf2)
        log.info("monocular map from frames %d and %d (%s, parallax %.1f deg): %d points",
                 ref.index, cur.index, res.model, res.parallax_deg, rows.shape[0])
        self.reference = None
        return kf2
