"""Descriptor matching: projection search through a keypoint grid, and brute force.

All searches are vectorised: candidate (query, keypoint) pairs are generated from a uniform
grid of cells, Hamming distances are computed for all pairs at once (``np.bitwise_count`` on
64-bit words), and the best match per query and then per keypoint is kept. The projection
search does the same in one compiled pass where numba is there (:func:`_search_kernel`, the
same matches: tested).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from edge import jit
from edge.features.types import LEVEL_SCALE, N_LEVELS, SCALE_FACTOR

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: Descriptor distance above which nothing is a match (ORB-SLAM2 TH_HIGH).
TH_HIGH: int = 100
#: Stricter distance for matches that create points (ORB-SLAM2 TH_LOW).
TH_LOW: int = 50


def hamming(a: NDArray[np.uint8], b: NDArray[np.uint8]) -> I64:
    """Row-wise Hamming distance of two ``(m, 32)`` uint8 descriptor arrays -> ``(m,)``."""
    if a.shape[0] == 0:
        return np.zeros(0, np.int64)
    x = np.ascontiguousarray(a).view(np.uint64) ^ np.ascontiguousarray(b).view(np.uint64)
    return np.bitwise_count(x).sum(axis=1, dtype=np.int64)


def hamming_matrix(a: NDArray[np.uint8], b: NDArray[np.uint8]) -> I64:
    """All-pairs Hamming distances ``(len(a), len(b))``."""
    if a.shape[0] == 0 or b.shape[0] == 0:
        return np.zeros((a.shape[0], b.shape[0]), np.int64)
    x = np.ascontiguousarray(a).view(np.uint64)[:, None, :] ^ np.ascontiguousarray(b).view(
        np.uint64
    )[None, :, :]
    return np.bitwise_count(x).sum(axis=2, dtype=np.int64)


class KeypointGrid:
    """Keypoints bucketed in square cells, for "which keypoints lie near (u, v)" queries.

    Cells are numbered row by row; the keypoints are sorted by cell, so the cells ``x0..x1``
    of one row of cells hold ONE contiguous run of the sorted keypoints (``ptr``).
    """

    def __init__(self, xy: F64, width: int, height: int, cell_px: float = 16.0) -> None:
        self.cell = float(cell_px)
        self.ncx = max(1, int(np.ceil(width / self.cell)))
        self.ncy = max(1, int(np.ceil(height / self.cell)))
        cx = np.clip((xy[:, 0] // self.cell).astype(np.int64), 0, self.ncx - 1)
        cy = np.clip((xy[:, 1] // self.cell).astype(np.int64), 0, self.ncy - 1)
        cell_id = cy * self.ncx + cx
        self.order = np.argsort(cell_id, kind="stable")
        counts = np.bincount(cell_id, minlength=self.ncx * self.ncy)
        #: ``(cells + 1,)``: the keypoints of cell ``c`` are ``order[ptr[c]:ptr[c + 1]]``.
        self.ptr = np.zeros(counts.shape[0] + 1, np.int64)
        np.cumsum(counts, out=self.ptr[1:])
        self.xy = xy
        self.sorted_x = np.ascontiguousarray(xy[self.order, 0], np.float64)  # sorted order
        self.sorted_y = np.ascontiguousarray(xy[self.order, 1], np.float64)

    def pairs_within(self, uv: F64, radius: F64) -> tuple[I64, I64]:
        """``(query, keypoint)`` index pairs with ``|dx| <= r`` and ``|dy| <= r`` (a box).

        ``uv``: ``(m, 2)`` query pixels; ``radius``: ``(m,)`` pixels. The candidates are the
        keypoints of the cells the box touches: one run of the sorted keypoints per query and
        row of cells. Pairs come grouped by query (ascending), in no particular order within.
        """
        m = uv.shape[0]
        if m == 0 or self.xy.shape[0] == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        u, v = uv[:, 0], uv[:, 1]
        x0 = np.clip(np.floor((u - radius) / self.cell), 0, self.ncx - 1).astype(np.int64)
        x1 = np.clip(np.floor((u + radius) / self.cell), 0, self.ncx - 1).astype(np.int64)
        y0 = np.clip(np.floor((v - radius) / self.cell), 0, self.ncy - 1).astype(np.int64)
        y1 = np.clip(np.floor((v + radius) / self.cell), 0, self.ncy - 1).astype(np.int64)
        n_rows = y1 - y0 + 1
        q = np.repeat(np.arange(m), n_rows)
        row = np.arange(q.size) - np.repeat(np.cumsum(n_rows) - n_rows - y0, n_rows)
        begin = self.ptr[row * self.ncx + x0[q]]
        cnt = self.ptr[row * self.ncx + x1[q] + 1] - begin
        total = int(cnt.sum())
        if total == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        qi = np.repeat(q, cnt)
        pos = np.arange(total) + np.repeat(begin - (np.cumsum(cnt) - cnt), cnt)
        r = radius[qi]
        keep = ((np.abs(self.sorted_x[pos] - u[qi]) <= r)
                & (np.abs(self.sorted_y[pos] - v[qi]) <= r))
        return qi[keep], self.order[pos[keep]].astype(np.int64)


@dataclass(frozen=True)
class Matches:
    """``k`` one-to-one matches: ``query`` indices, ``train`` indices and their distances."""

    query: I64
    train: I64
    distance: I64

    def __len__(self) -> int:
        return int(self.query.shape[0])


def best_unique(
    qi: I64,
    ki: I64,
    dist: I64,
    th: int,
    ratio: float,
    *,
    level: NDArray[np.int32] | None = None,
) -> Matches:
    """Keep the best candidate per query (below ``th``, passing the ratio test), then the best
    query per keypoint.

    The ratio test ``best < ratio * second`` applies when the second-best candidate is on the
    same pyramid ``level`` (per keypoint, indexed by ``ki``) as the best, or always when
    ``level`` is None. ``ratio >= 1`` disables it.
    """
    if qi.shape[0] == 0:
        e = np.zeros(0, np.int64)
        return Matches(e, e, e)
    # sort by (query, distance, keypoint) through one packed int64 key (faster than lexsort);
    # ties go to the lower keypoint index, whatever the input order
    key = (qi.astype(np.int64) << 30) | (np.clip(dist, 0, 511).astype(np.int64) << 21) | ki
    order = np.argsort(key)
    qs, ks, ds = qi[order], ki[order], dist[order]
    first = np.ones(qs.shape[0], bool)
    first[1:] = qs[1:] != qs[:-1]
    idx_first = np.flatnonzero(first)
    has_second = np.zeros(idx_first.shape[0], bool)
    nxt = idx_first + 1
    ok_n = nxt < qs.shape[0]
    has_second[ok_n] = qs[nxt[ok_n]] == qs[idx_first[ok_n]]
    best_q, best_k, best_d = qs[idx_first], ks[idx_first], ds[idx_first]
    keep = best_d <= th
    if ratio < 1.0:
        sec = np.where(has_second, nxt, idx_first)
        sec_d = ds[sec]
        same = np.ones_like(has_second) if level is None else level[ks[sec]] == level[best_k]
        fail = has_second & same & (best_d > ratio * sec_d)
        keep &= ~fail
    best_q, best_k, best_d = best_q[keep], best_k[keep], best_d[keep]
    order = np.argsort((best_k << 30) | (np.clip(best_d, 0, 511) << 21) | best_q)
    best_q, best_k, best_d = best_q[order], best_k[order], best_d[order]
    first = np.ones(best_k.shape[0], bool)
    first[1:] = best_k[1:] != best_k[:-1]
    return Matches(best_q[first], best_k[first], best_d[first])


def predict_level(dist: F64, ref_dist: F64, ref_octave: NDArray[np.int32]) -> NDArray[np.int32]:
    """Pyramid level a point should be detected at from distance ``dist`` (ORB scale model)."""
    max_d = ref_dist * LEVEL_SCALE[ref_octave]
    with np.errstate(divide="ignore", invalid="ignore"):
        lvl = np.ceil(np.log(max_d / np.maximum(dist, 1e-9)) / np.log(SCALE_FACTOR))
    return np.clip(np.nan_to_num(lvl, nan=0.0), 0, N_LEVELS - 1).astype(np.int32)


def match_brute_force(
    desc_query: NDArray[np.uint8], desc_train: NDArray[np.uint8], th: int, ratio: float
) -> Matches:
    """Nearest-neighbour descriptor matching with a ratio test, one-to-one."""
    if desc_query.shape[0] == 0 or desc_train.shape[0] < 2:
        e = np.zeros(0, np.int64)
        return Matches(e, e, e)
    d, idx = cv2.batchDistance(
        np.ascontiguousarray(desc_query),
        np.ascontiguousarray(desc_train),
        cv2.CV_32S,
        normType=cv2.NORM_HAMMING,
        K=2,
    )
    d = d.astype(np.int64)
    idx = idx.astype(np.int64)
    keep = (d[:, 0] <= th) & (d[:, 0] < ratio * d[:, 1]) & (idx[:, 0] >= 0)
    q = np.flatnonzero(keep).astype(np.int64)
    return best_unique(q, idx[keep, 0], d[keep, 0], th, 1.0)


@dataclass(frozen=True)
class ProjectionQuery:
    """Map points to look for in a frame.

    ``xyz (m, 3)`` world positions, ``descriptor (m, 32)``, ``ref_dist (m,)`` / ``ref_octave
    (m,)`` the distance and level at which each was first seen (scale prediction), ``normal``
    ``(m, 3)`` mean viewing direction or None (then no viewing-angle test).
    """

    xyz: F64
    descriptor: NDArray[np.uint8]
    ref_dist: F64
    ref_octave: NDArray[np.int32]
    normal: F64 | None = None


def search_by_projection(
    T_cam_world: F64,
    query: ProjectionQuery,
    *,
    kp_xy: F64,
    kp_octave: NDArray[np.int32],
    kp_desc: NDArray[np.uint8],
    kp_u_right: F64,
    available: NDArray[np.bool_],
    camera_fx_fy_cx_cy_bf: tuple[float, float, float, float, float],
    image_size: tuple[int, int],
    radius_px: float,
    th: int = TH_HIGH,
    ratio: float = 0.8,
    grid: KeypointGrid | None = None,
) -> tuple[Matches, NDArray[np.bool_]]:
    """Project map points with a pose and match each to a free keypoint near its projection.

    A point is *visible* when it projects inside the image, in front of the camera, within
    its scale-invariance distance range and (with normals) seen at less than 60 degrees from
    its mean viewing direction. Candidates are ``available`` keypoints inside a box of
    ``radius_px * scale(predicted level)`` around the projection, on the predicted level or
    next to it, and (stereo keypoints) with a right-image ``x`` within the same radius of the
    predicted one. Returns the one-to-one matches (``query`` = point index, ``train`` =
    keypoint index) and the ``(m,)`` visibility mask.
    """
    fx, fy, cx, cy, bf = camera_fx_fy_cx_cy_bf
    w, h = image_size
    if jit.AVAILABLE:
        if grid is None:
            grid = KeypointGrid(kp_xy, w, h)
        visible = np.zeros(query.xyz.shape[0], bool)
        normal = query.normal if query.normal is not None else np.zeros((0, 3))
        q_out, k_out, d_out = _search_kernel(
            np.ascontiguousarray(query.xyz, np.float64),
            np.ascontiguousarray(query.descriptor).view(np.uint64),
            np.ascontiguousarray(T_cam_world, np.float64), np.asarray(query.ref_dist, np.float64),
            query.ref_octave.astype(np.int64), np.ascontiguousarray(normal, np.float64),
            np.array([fx, fy, cx, cy, bf, w, h, radius_px]), LEVEL_SCALE,
            float(np.log(SCALE_FACTOR)), grid.cell, grid.ncx, grid.ncy, grid.ptr,
            grid.order.astype(np.int64), grid.sorted_x, grid.sorted_y, available,
            kp_octave.astype(np.int64), np.asarray(kp_u_right, np.float64),
            np.ascontiguousarray(kp_desc).view(np.uint64), int(th), float(ratio), visible)
        return Matches(q_out, k_out, d_out), visible
    Xc = query.xyz @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    z = Xc[:, 2]
    front = z > 1e-6
    zs = np.where(front, z, 1.0)
    u = fx * Xc[:, 0] / zs + cx
    v = fy * Xc[:, 1] / zs + cy
    visible = front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    center = -T_cam_world[:3, :3].T @ T_cam_world[:3, 3]
    ray = query.xyz - center
    dist = np.linalg.norm(ray, axis=1)
    max_d = query.ref_dist * LEVEL_SCALE[query.ref_octave] * 1.2
    min_d = query.ref_dist * LEVEL_SCALE[query.ref_octave] / LEVEL_SCALE[-1] * 0.8
    visible &= (dist >= min_d) & (dist <= max_d)
    if query.normal is not None:
        cos = np.einsum("ij,ij->i", ray, query.normal) / np.maximum(dist, 1e-12)
        visible &= cos >= 0.5
    qv = np.flatnonzero(visible)
    e = np.zeros(0, np.int64)
    if qv.shape[0] == 0:
        return Matches(e, e, e), visible
    level = predict_level(dist[qv], query.ref_dist[qv], query.ref_octave[qv])
    radius = radius_px * LEVEL_SCALE[level]
    if grid is None:
        grid = KeypointGrid(kp_xy, w, h)
    ur_pred = u[qv] - bf / zs[qv]
    uv = np.stack([u[qv], v[qv]], axis=1)
    qi, ki = grid.pairs_within(uv, radius)
    keep = available[ki] & (np.abs(kp_octave[ki] - level[qi]) <= 1)
    ur_kp = kp_u_right[ki]
    keep &= ~(np.isfinite(ur_kp) & (np.abs(ur_kp - ur_pred[qi]) > radius[qi]))
    qi, ki = qi[keep], ki[keep]
    d = hamming(query.descriptor[qv[qi]], kp_desc[ki])
    found = best_unique(qi, ki, d, th, ratio, level=kp_octave)
    return Matches(qv[found.query].astype(np.int64), found.train, found.distance), visible


def warm_up() -> None:
    """Load (or, on a first run, compile) the search kernel now, before the first frame, so that
    a camera's first frame does not wait for it."""
    if jit.AVAILABLE:
        rng = np.random.default_rng(0)
        xyz = np.c_[rng.uniform(-1, 1, (8, 2)), np.full(8, 4.0)]
        desc = rng.integers(0, 256, (8, 32), dtype=np.uint8)
        q = ProjectionQuery(xyz, desc, np.full(8, 4.0), np.zeros(8, np.int32), None)
        search_by_projection(np.eye(4), q, kp_xy=xyz[:, :2] * 100 + 320,
                             kp_octave=np.zeros(8, np.int32), kp_desc=desc,
                             kp_u_right=np.full(8, np.nan, np.float32),
                             available=np.ones(8, bool),
                             camera_fx_fy_cx_cy_bf=(400.0, 400.0, 320.0, 240.0, 40.0),
                             image_size=(640, 480), radius_px=7.5)


@jit.kernel
def _search_kernel(xyz: Any, qdesc: Any, T: Any, ref_dist: Any, ref_octave: Any, normal: Any,
                   cam: Any,
                   level_scale: Any, log_scale: float, cell: float, ncx: int, ncy: int,
                   ptr: Any, order: Any, sx: Any, sy: Any, available: Any, kp_octave: Any,
                   kp_ur: Any, kdesc: Any, th: int, ratio: float, visible: Any) -> Any:
    """:func:`search_by_projection` in one pass over the points: the visibility tests and the
    predicted level, then :meth:`KeypointGrid.pairs_within`, the candidate tests,
    :func:`hamming` and :func:`best_unique` -- per point the best and second best candidate by
    ``(distance, keypoint)``, the order of ``best_unique``'s sort; then, per keypoint, the
    point of lowest ``(distance, point)``. ``cam``: ``fx, fy, cx, cy, bf, width, height,
    radius_px``; ``normal`` ``(0, 3)`` for none; ``visible`` ``(m,)`` is filled. Returns
    ``(point, keypoint, distance)`` int64 arrays ordered by keypoint, as ``best_unique``'s."""
    fx, fy, cx, cy, bf = cam[0], cam[1], cam[2], cam[3], cam[4]
    w, h, radius_px = cam[5], cam[6], cam[7]
    n_levels = level_scale.shape[0]
    center = np.empty(3)
    for c in range(3):
        center[c] = -(T[0, c] * T[0, 3] + T[1, c] * T[1, 3] + T[2, c] * T[2, 3])
    m = xyz.shape[0]
    n = kp_octave.shape[0]
    best_k = np.full(m, -1, np.int64)
    best_d = np.zeros(m, np.int64)
    for q in range(m):
        X, Y, Z = xyz[q, 0], xyz[q, 1], xyz[q, 2]
        z = T[2, 0] * X + T[2, 1] * Y + T[2, 2] * Z + T[2, 3]
        if not z > 1e-6:
            continue
        uq = fx * (T[0, 0] * X + T[0, 1] * Y + T[0, 2] * Z + T[0, 3]) / z + cx
        vq = fy * (T[1, 0] * X + T[1, 1] * Y + T[1, 2] * Z + T[1, 3]) / z + cy
        if not (uq >= 0 and uq < w and vq >= 0 and vq < h):
            continue
        rx, ry, rz = X - center[0], Y - center[1], Z - center[2]
        dist = np.sqrt(rx * rx + ry * ry + rz * rz)
        scaled = ref_dist[q] * level_scale[ref_octave[q]]
        if not (dist >= scaled / level_scale[n_levels - 1] * 0.8 and dist <= scaled * 1.2):
            continue
        if normal.shape[0] > 0:
            cos = (rx * normal[q, 0] + ry * normal[q, 1] + rz * normal[q, 2]) / max(dist, 1e-12)
            if not cos >= 0.5:
                continue
        visible[q] = True
        lvl_f = np.ceil(np.log(scaled / max(dist, 1e-9)) / log_scale)
        lvl = 0 if np.isnan(lvl_f) else int(min(max(lvl_f, 0.0), n_levels - 1.0))
        best_lvl = lvl
        r = radius_px * level_scale[lvl]
        ur_pred = uq - bf / z
        x0 = min(max(int(np.floor((uq - r) / cell)), 0), ncx - 1)
        x1 = min(max(int(np.floor((uq + r) / cell)), 0), ncx - 1)
        y0 = min(max(int(np.floor((vq - r) / cell)), 0), ncy - 1)
        y1 = min(max(int(np.floor((vq + r) / cell)), 0), ncy - 1)
        b_d = 1 << 30
        b_k = -1
        s_d = 1 << 30
        s_k = -1
        for row in range(y0, y1 + 1):
            for pos in range(ptr[row * ncx + x0], ptr[row * ncx + x1 + 1]):
                if abs(sx[pos] - uq) > r or abs(sy[pos] - vq) > r:
                    continue
                k = order[pos]
                if not available[k] or abs(kp_octave[k] - best_lvl) > 1:
                    continue
                if np.isfinite(kp_ur[k]) and abs(kp_ur[k] - ur_pred) > r:
                    continue
                d = 0
                for word in range(4):  # popcount (LLVM turns this into the instruction)
                    x = qdesc[q, word] ^ kdesc[k, word]
                    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
                    x = ((x & np.uint64(0x3333333333333333))
                         + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333)))
                    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
                    d += int((x * np.uint64(0x0101010101010101)) >> np.uint64(56))
                if d < b_d or (d == b_d and k < b_k):
                    s_d, s_k = b_d, b_k
                    b_d, b_k = d, k
                elif d < s_d or (d == s_d and k < s_k):
                    s_d, s_k = d, k
        if b_k < 0 or b_d > th:
            continue
        if ratio < 1.0 and s_k >= 0 and kp_octave[s_k] == kp_octave[b_k] and b_d > ratio * s_d:
            continue
        best_k[q] = b_k
        best_d[q] = b_d
    # one query per keypoint: the lowest (distance, query)
    owner = np.full(n, -1, np.int64)
    for q in range(m):
        k = best_k[q]
        if k < 0:
            continue
        o = owner[k]
        if o < 0 or best_d[q] < best_d[o]:
            owner[k] = q
    count = 0
    for k in range(n):
        if owner[k] >= 0:
            count += 1
    out_q = np.empty(count, np.int64)
    out_k = np.empty(count, np.int64)
    out_d = np.empty(count, np.int64)
    i = 0
    for k in range(n):
        if owner[k] >= 0:
            out_q[i] = owner[k]
            out_k[i] = k
            out_d[i] = best_d[owner[k]]
            i += 1
    return out_q, out_k, out_d
