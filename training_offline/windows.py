"""Step 2, localise: sliding windows whose outlier/inlier ratio jumps (the outlier score S).

For a window ``w`` on frame ``p`` and its counterpart ``w'`` on frame ``p' = p - gap`` (the paper:
3 frames), the counterpart is where the same physical directions were seen: the points of ``p'``
are carried into ``p`` by the rotation homography ``H = K · R_cw(p) · R_wc(p') · K⁻¹`` (the
camera's rotation from the SLAM's trajectory; translation is ignored, as in the paper) and
counted in the same rectangle. With densities replaced by counts (the two windows have the same
area)::

    ratio(w) = (outliers + a) / (inliers + a)          a = 1: an empty window stays finite
    S        = ratio(w' on p') / ratio(w on p)

A mapped object that starts to move turns inliers into outliers, so its windows' ratio grows and
``S`` drops; ``w`` is dynamic when ``S < s_max`` (0.15: the ratio grew more than 6.7x in ``gap``
frames) and the counts are large enough to mean something: at least ``min_inliers_before``
inliers in ``w'`` (something was mapped there) and ``min_outliers_now`` outliers in ``w``.

Window sizes are 100/200/300/400 px and the stride 50 px at 1280 px wide, scaled with the width.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from training_offline.harvest import Harvest

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class WindowParams:
    """Parameters of the window search (sizes and stride at 1280 px wide)."""

    sizes_1280: tuple[int, ...] = (100, 200, 300, 400)
    stride_1280: int = 50
    gap: int = 3
    s_max: float = 0.15
    prior: float = 1.0
    min_inliers_before: int = 4
    min_outliers_now: int = 4
    pool: int = 1

    def scaled(self, width: int) -> tuple[list[int], int]:
        f = width / 1280.0
        return [max(8, round(s * f)) for s in self.sizes_1280], max(4, round(self.stride_1280 * f))


@dataclass(frozen=True)
class WindowScores:
    """Every scored window: ``boxes`` ``(k, 5)`` int (frame position, x0, y0, x1, y1),
    ``S``/``in_before``/``out_now`` ``(k,)``; ``min_S`` ``(n,)`` per frame (inf where none
    passed the count guards), ``fired`` ``(k,)`` bool."""

    boxes: NDArray[np.int64]
    S: F64
    in_before: NDArray[np.int64]
    out_now: NDArray[np.int64]
    fired: NDArray[np.bool_]
    min_S: F64

    def dynamic(self) -> NDArray[np.int64]:
        """``(k, 5)`` the windows that fired."""
        return self.boxes[self.fired]


def window_grid(width: int, height: int, params: WindowParams) -> NDArray[np.int64]:
    """``(k, 4)`` x0, y0, x1, y1 (exclusive) of every window of every size on one image."""
    sizes, stride = params.scaled(width)
    out = []
    for s in sizes:
        if s > width or s > height:
            continue
        xs = list(range(0, width - s + 1, stride))
        ys = list(range(0, height - s + 1, stride))
        if xs[-1] != width - s:
            xs.append(width - s)
        if ys[-1] != height - s:
            ys.append(height - s)
        gx, gy = np.meshgrid(xs, ys)
        x0, y0 = gx.ravel(), gy.ravel()
        out.append(np.stack([x0, y0, x0 + s, y0 + s], axis=1))
    return np.concatenate(out).astype(np.int64)


def rotation_homography(K: F64, R_world_cam_p: F64, R_world_cam_q: F64) -> F64:
    """``H`` taking pixels of frame ``q`` to frame ``p`` under a pure rotation."""
    R_p_q = R_world_cam_p.T @ R_world_cam_q
    return K @ R_p_q @ np.linalg.inv(K)


def warp_points(H: F64, xy: NDArray[np.floating]) -> F64:
    """``(n, 2)`` pixels mapped by ``H`` (points that land behind the camera become NaN)."""
    if xy.shape[0] == 0:
        return np.zeros((0, 2))
    p = np.c_[xy.astype(np.float64), np.ones(xy.shape[0])] @ H.T
    w = p[:, 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        q = p[:, :2] / w
    q[(w[:, 0] <= 1e-9)] = np.nan
    return q


def _integral(xy: F64, width: int, height: int) -> NDArray[np.int64]:
    """Integral image of point counts, ``(height + 1, width + 1)``."""
    ok = np.isfinite(xy).all(axis=1)
    c = np.floor(xy[ok]).astype(np.int64)
    inside = (c[:, 0] >= 0) & (c[:, 0] < width) & (c[:, 1] >= 0) & (c[:, 1] < height)
    c = c[inside]
    ii = np.zeros((height + 1, width + 1), np.int64)
    np.add.at(ii, (c[:, 1] + 1, c[:, 0] + 1), 1)
    return np.asarray(ii.cumsum(axis=0).cumsum(axis=1), np.int64)


def _window_sums(ii: NDArray[np.int64], win: NDArray[np.int64]) -> NDArray[np.int64]:
    x0, y0, x1, y1 = win.T
    return np.asarray(ii[y1, x1] - ii[y0, x1] - ii[y1, x0] + ii[y0, x0], np.int64)


def _pooled(h: Harvest, frames: range, i: int, moving: NDArray[np.bool_] | None
            ) -> tuple[F64, F64]:
    """Inliers and (motion-verified) outliers of ``frames``, carried into frame ``i`` by their
    rotation homographies: ``(xy_in, xy_out)``."""
    ins, outs = [], []
    for j in frames:
        xy, inl = h.points(j)
        a = int(h.offsets[j])
        out = ~inl if moving is None else (~inl & moving[a:a + inl.shape[0]])
        q = xy.astype(np.float64)
        if j != i:
            q = warp_points(rotation_homography(h.K, h.R_world_cam[i], h.R_world_cam[j]), q)
        ins.append(q[inl])
        outs.append(q[out])
    return np.concatenate(ins), np.concatenate(outs)


def score_windows(h: Harvest, params: WindowParams, moving: NDArray[np.bool_] | None = None
                  ) -> WindowScores:
    """Score every window of every frame that has a tracked frame ``gap`` earlier in its map.

    ``moving`` (``(len(h.xy),)`` bool, optional) keeps only the outliers whose image motion a
    static world cannot explain (:mod:`training_offline.motion`); ``params.pool`` frames are
    pooled on each side (``p .. p+pool-1`` against ``p-gap-pool+1 .. p-gap``), so an object
    whose few features turn into outliers over several frames still adds up.
    """
    win = window_grid(h.width, h.height, params)
    tracked = h.tracked()
    boxes, S_all, inb, outn = [], [], [], []
    min_S = np.full(len(h), np.inf)
    T = max(1, params.pool)
    for i in range(params.gap + T - 1, len(h) - T + 1):
        now = range(i, i + T)
        before = range(i - params.gap - T + 1, i - params.gap + 1)
        group = [*before, *now]
        if not all(tracked[j] and h.map_id[j] == h.map_id[i] for j in group):
            continue
        in_now, out_now = _pooled(h, now, i, moving)
        in_bef, out_bef = _pooled(h, before, i, moving)
        n_in_p = _window_sums(_integral(in_now, h.width, h.height), win)
        n_out_p = _window_sums(_integral(out_now, h.width, h.height), win)
        n_in_q = _window_sums(_integral(in_bef, h.width, h.height), win)
        n_out_q = _window_sums(_integral(out_bef, h.width, h.height), win)
        a = params.prior
        ratio_now = (n_out_p + a) / (n_in_p + a)
        ratio_before = (n_out_q + a) / (n_in_q + a)
        S = ratio_before / ratio_now
        valid = (n_in_q >= params.min_inliers_before) & (n_out_p >= params.min_outliers_now)
        if valid.any():
            min_S[i] = float(S[valid].min())
            k = np.flatnonzero(valid)
            boxes.append(np.c_[np.full(k.shape[0], i), win[k]])
            S_all.append(S[k])
            inb.append(n_in_q[k])
            outn.append(n_out_p[k])
    if boxes:
        B = np.concatenate(boxes).astype(np.int64)
        Sv = np.concatenate(S_all)
        return WindowScores(B, Sv, np.concatenate(inb), np.concatenate(outn),
                            Sv < params.s_max, min_S)
    z = np.zeros(0, np.int64)
    return WindowScores(np.zeros((0, 5), np.int64), np.zeros(0), z, z, np.zeros(0, bool), min_S)
