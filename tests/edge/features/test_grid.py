"""Round-robin selection over cells and the runs of empty cells."""

from __future__ import annotations

import numpy as np
import pytest

from edge.features.grid import CellGrid, spread_over_grid, spread_over_grid_groups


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


def test_groups_are_spread_as_if_each_were_alone() -> None:
    # Two groups (levels): cells 0-1 belong to group 0, cells 2-3 to group 1.
    cell = np.array([0, 0, 1, 2, 2, 2, 3, 1, 3])
    group = np.array([0, 0, 0, 1, 1, 1, 1, 0, 1])
    resp = np.array([10, 40, 30, 5, 50, 20, 60, 35, 7], dtype=np.float32)
    # group 0: rank 0 = idx 1 (40, cell 0), 7 (35, cell 1); rank 1 = idx 2 (30), 0 (10)
    # group 1: rank 0 = idx 6 (60, cell 3), 4 (50, cell 2); rank 1 = idx 5 (20), 8 (7); rank 2 = 3
    got = spread_over_grid_groups(cell, group, resp, np.array([3, 4]))
    assert got.tolist() == [1, 7, 2, 6, 4, 5, 8]
    for g, keep in ((0, 3), (1, 4)):
        idx = np.flatnonzero(group == g)
        alone = idx[spread_over_grid(cell[idx], resp[idx], keep)]
        assert got[group[got] == g].tolist() == alone.tolist()
    # A group asking for nothing gets nothing; one asking for more gets all it has.
    assert spread_over_grid_groups(cell, group, resp, np.array([0, 99])).tolist() == [6, 4, 5, 8, 3]


def test_the_compiled_selection_is_numpys_to_the_index(monkeypatch: pytest.MonkeyPatch) -> None:
    # Random candidates with many ties (scores 0..39 over a few cells), several groups, quotas
    # from none to all: the counting-sort kernel must choose the same candidates in the same
    # order as the numpy code (ties by index).
    from edge import jit

    assert jit.AVAILABLE
    rng = np.random.default_rng(11)
    for _ in range(200):
        n = int(rng.integers(1, 3000))
        n_groups, per = int(rng.integers(1, 9)), int(rng.integers(1, 60))
        group = np.sort(rng.integers(0, n_groups, n)).astype(np.int64)
        cell = group * per + rng.integers(0, per, n)
        resp = rng.integers(0, 40, n).astype(np.float32)
        keep = rng.integers(0, n + 1, n_groups).astype(np.int64)
        got = spread_over_grid_groups(cell, group, resp, keep)
        with monkeypatch.context() as m:
            m.setattr(jit, "AVAILABLE", False)
            want = spread_over_grid_groups(cell, group, resp, keep)
        np.testing.assert_array_equal(got, want)
