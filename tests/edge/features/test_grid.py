"""Round-robin selection over cells and the runs of empty cells."""

from __future__ import annotations

import numpy as np

from edge.features.grid import CellGrid, empty_cell_runs, spread_over_grid


def test_best_of_every_cell_comes_before_any_second_best() -> None:
    cell = np.array([0, 0, 0, 1, 1, 2, 3, 3, 3, 3])
    resp = np.array([10, 50, 30, 20, 25, 5, 90, 80, 70, 60], dtype=np.float32)
    # rank 0: idx 1 (50), 4 (25), 5 (5), 6 (90); ordered by response: 6, 1, 4, 5
    # rank 1: idx 2 (30), 3 (20), 7 (80) -> 7, 2, 3
    assert spread_over_grid(cell, resp, 4).tolist() == [6, 1, 4, 5]
    assert spread_over_grid(cell, resp, 6).tolist() == [6, 1, 4, 5, 7, 2]
    assert sorted(spread_over_grid(cell, resp, 100).tolist()) == list(range(10))
    assert spread_over_grid(cell, resp, 0).size == 0


def test_cell_grid_tiles_the_region() -> None:
    g = CellGrid.covering(19.0, 19.0, 714.0, 442.0, 30.0)
    assert (g.cols, g.rows) == (24, 15)
    xy = np.array([[19.0, 19.0], [19.0 + 714.0 - 0.01, 19.0 + 442.0 - 0.01], [48.0, 19.0]],
                  dtype=np.float32)
    assert g.cell_of(xy).tolist() == [0, 24 * 15 - 1, 0]


def test_empty_runs() -> None:
    occ = np.array([[1, 0, 0, 1, 0], [0, 0, 0, 0, 0], [1, 1, 1, 1, 1]], dtype=bool)
    assert empty_cell_runs(occ) == [(0, 1, 3), (0, 4, 5), (1, 0, 5)]
