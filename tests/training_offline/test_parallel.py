"""The mask steps' worker pool: same results, in the same order, with one job or several."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from training_offline import parallel

REC = Path(__file__).resolve().parents[2] / "recordings" / "easy_car"


def _frame_stats(i: int) -> tuple[int, float, int]:
    img = parallel.WORKER["images"][i]
    return i, float(img.mean()), int(parallel.WORKER["offset"])


def test_pack_round_trips_any_mask() -> None:
    rng = np.random.default_rng(1)
    for shape in ((1, 1), (7, 13), (480, 752)):
        m = rng.random(shape) > 0.7
        np.testing.assert_array_equal(parallel.unpack(parallel.pack(m)), m)


def test_workers_give_what_one_process_gives_in_input_order() -> None:
    items = [9, 2, 30, 2, 17]
    one = list(parallel.run_all(_frame_stats, items, REC, {"offset": 5}, jobs=1))
    two = list(parallel.run_all(_frame_stats, items, REC, {"offset": 5}, jobs=2))
    assert one == two
    assert [i for i, _, _ in two] == items and all(o == 5 for _, _, o in two)
    assert parallel.WORKER == {}  # the in-process run leaves nothing behind


def test_jobs_never_exceed_the_tasks() -> None:
    assert parallel.jobs_for(8, 3) == 3
    assert parallel.jobs_for(1, 3) == 1
    assert parallel.jobs_for(4, 0) == 1
    assert parallel.jobs_for(0, 100) >= 1
