"""Spread keypoints over the image: keep the strongest per grid cell, round-robin over cells.

ORB-SLAM2 runs FAST per ~30 px cell and thins the result with an octree so that keypoints cover the
whole image. The equivalent here, vectorised: each candidate gets its cell and its rank inside the
cell by response (rank 0 = strongest); candidates are then taken by increasing rank, strongest first
within a rank, until the quota is filled: first the best corner of every cell, then the second best
of every cell, and so on. Which candidates exist per cell (high FAST threshold, low one where a
cell has nothing) is decided by the caller, :mod:`edge.features.orb`.
:func:`spread_over_grid_groups` does the same for all pyramid levels in one pass, each level with
its own quota.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from edge import jit


@dataclass(frozen=True)
class CellGrid:
    """``rows x cols`` cells of ``cell_w x cell_h`` pixels whose top-left corner is ``origin``."""

    origin_x: float
    origin_y: float
    cell_w: float
    cell_h: float
    cols: int
    rows: int

    @staticmethod
    def covering(x0: float, y0: float, width: float, height: float, cell_px: float) -> CellGrid:
        """Cells of about ``cell_px`` that tile the ``width x height`` region at ``(x0, y0)``."""
        cols = max(1, round(width / cell_px))
        rows = max(1, round(height / cell_px))
        return CellGrid(x0, y0, width / cols, height / rows, cols, rows)

    def cell_of(self, xy: NDArray[np.float32]) -> NDArray[np.int64]:
        """Row-major cell number ``(n,)`` of ``(n, 2)`` positions (outside ones are clamped)."""
        cx = np.clip((xy[:, 0] - self.origin_x) // self.cell_w, 0, self.cols - 1)
        cy = np.clip((xy[:, 1] - self.origin_y) // self.cell_h, 0, self.rows - 1)
        return (cy * self.cols + cx).astype(np.int64)


def spread_over_grid(
    cell: NDArray[np.int64], response: NDArray[np.float32], n_keep: int
) -> NDArray[np.intp]:
    """Indices of at most ``n_keep`` candidates, spread round-robin over their cells.

    Args:
        cell: ``(n,)`` non-negative cell number of each candidate.
        response: ``(n,)`` corner strength, non-negative, compared after rounding to integers
            (FAST scores are integers in ``[0, 255]``).
        n_keep: how many to keep (all are kept when ``n <= n_keep``).

    Returns:
        ``(min(n, n_keep),)`` indices into the candidates, in the order they were chosen
        (by rank inside their cell, then strongest first; ties by index).
    """
    group = np.zeros(cell.shape[0], dtype=np.int64)
    return spread_over_grid_groups(cell, group, response, np.array([max(0, n_keep)]))


def spread_over_grid_groups(
    cell: NDArray[np.int64],
    group: NDArray[np.int64],
    response: NDArray[np.float32],
    n_keep: NDArray[np.int64],
) -> NDArray[np.intp]:
    """:func:`spread_over_grid` for several groups (pyramid levels) in one vectorised pass.

    Args:
        cell: ``(n,)`` non-negative cell number, unique across groups (a cell belongs to one
            group: number the cells of group ``g`` after those of group ``g - 1``).
        group: ``(n,)`` group of each candidate, ``0 <= group < len(n_keep)``.
        response: ``(n,)`` corner strength, as for :func:`spread_over_grid`.
        n_keep: ``(n_groups,)`` how many to keep in each group.

    Returns:
        Indices into the candidates: group by group (ascending), and inside a group the first
        ``n_keep[g]`` in round-robin order, exactly what :func:`spread_over_grid` gives on that
        group's candidates alone.
    """
    n = cell.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    if jit.AVAILABLE:
        cell64 = np.ascontiguousarray(cell, np.int64)
        group64 = np.ascontiguousarray(group, np.int64)
        out = np.empty(n, np.int64)
        m = _spread_kernel(cell64, group64, np.rint(response).astype(np.int64),
                           np.ascontiguousarray(n_keep, np.int64), int(cell64.max()) + 1,
                           int(group64.max()) + 1, out)
        return out[:m].astype(np.intp)
    r = np.rint(response).astype(np.int64)
    r_span = int(r.max()) + 1
    weak_first = r_span - 1 - r  # ascending = strongest first
    by_cell = np.argsort(cell * r_span + weak_first, kind="stable")
    cell_sorted = cell[by_cell]
    first = np.ones(n, dtype=bool)
    first[1:] = cell_sorted[1:] != cell_sorted[:-1]
    start = np.flatnonzero(first)
    counts: NDArray[np.intp] = np.diff(np.append(start, n)).astype(np.intp)
    rank = np.empty(n, dtype=np.int64)
    rank[by_cell] = np.arange(n) - np.repeat(start, counts)
    rank_span = int(rank.max()) + 1
    order = np.argsort((group * rank_span + rank) * r_span + weak_first, kind="stable")
    g_sorted = group[order]
    group_start = np.searchsorted(g_sorted, np.arange(n_keep.shape[0]))
    position = np.arange(n) - group_start[g_sorted]
    return order[position < n_keep[g_sorted]].astype(np.intp)


def warm_up() -> None:
    """Load (or compile) the selection kernel now (see :func:`edge.features.orb.warm_up`)."""
    if jit.AVAILABLE:
        one = np.zeros(1, np.int64)
        spread_over_grid_groups(one, one, np.zeros(1, np.float32), one + 1)


@jit.kernel
def _counting_order(key: Any, n_keys: int, order_in: Any, out: Any, counts: Any) -> None:
    """``out`` = ``order_in`` stably sorted by ``key[order_in]`` (keys in ``[0, n_keys)``)."""
    counts[: n_keys + 1] = 0
    for j in range(order_in.shape[0]):
        counts[key[order_in[j]] + 1] += 1
    for k in range(n_keys):
        counts[k + 1] += counts[k]
    for j in range(order_in.shape[0]):
        i = order_in[j]
        k = key[i]
        out[counts[k]] = i
        counts[k] += 1


@jit.kernel
def _spread_kernel(cell: Any, group: Any, r: Any, n_keep: Any, n_cells: int, n_groups: int,
                   out: Any) -> int:
    """:func:`spread_over_grid_groups` by stable counting sorts (the numpy code's two stable
    argsorts, as radix passes: the same order, ties by index alike); fills ``out`` and returns
    how many it chose."""
    n = cell.shape[0]
    r_span = 1
    for i in range(n):
        r_span = max(r_span, r[i] + 1)
    weak = np.empty(n, np.int64)
    for i in range(n):
        weak[i] = r_span - 1 - r[i]  # ascending = strongest first
    by_strength = np.empty(n, np.int64)
    a = np.empty(n, np.int64)
    b = np.empty(n, np.int64)
    counts = np.empty(max(n_cells, r_span, n, n_groups) + 2, np.int64)
    _counting_order(weak, r_span, np.arange(n), by_strength, counts)  # strongest first
    _counting_order(cell, n_cells, by_strength, b, counts)  # by cell, strength, index
    rank = np.empty(n, np.int64)
    prev = -1
    start = 0
    max_rank = 0
    for j in range(n):
        c = cell[b[j]]
        if c != prev:
            prev = c
            start = j
        rank[b[j]] = j - start
        max_rank = max(max_rank, j - start)
    _counting_order(rank, max_rank + 1, by_strength, b, counts)  # by rank, strength, index
    _counting_order(group, n_groups, b, a, counts)  # by group, rank, strength, index
    taken = np.zeros(n_groups, np.int64)
    m = 0
    for j in range(n):
        i = a[j]
        g = group[i]
        if taken[g] < n_keep[g]:
            taken[g] += 1
            out[m] = i
            m += 1
    return m
