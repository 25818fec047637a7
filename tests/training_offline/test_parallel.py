"""The mask steps' worker threads: same results, in the same order, with one job or several."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from training_offline import parallel

REC = Path(__file__).resolve().parents[2] / "recordings" / "easy_car"


def _frame_stats(i: int) -> tuple[int, float, int]:
    img = parallel.WORKER["images"][i]
    return i, float(img.mean()), int(parallel.WORKER["offset"])


def test_workers_give_what_one_process_gives_in_input_order() -> None:
    items = [9, 2, 30, 2, 17]
    one = list(parallel.run_all(_frame_stats, items, REC, {"offset": 5}, jobs=1))
    two = list(parallel.run_all(_frame_stats, items, REC, {"offset": 5}, jobs=2))
    assert one == two
    assert [i for i, _, _ in two] == items and all(o == 5 for _, _, o in two)
    with pytest.raises(KeyError):  # the in-process run leaves nothing behind
        parallel.WORKER["images"]


def test_jobs_never_exceed_the_tasks() -> None:
    assert parallel.jobs_for(8, 3) == 3
    assert parallel.jobs_for(1, 3) == 1
    assert parallel.jobs_for(4, 0) == 1
    assert parallel.jobs_for(0, 100) >= 1


def test_a_caller_script_without_a_main_guard_does_not_hang_the_pool(tmp_path: Path) -> None:
    # a process pool with "spawn" re-ran such a script in every worker, which failed
    import os
    import subprocess
    import sys

    script = tmp_path / "unguarded.py"
    script.write_text(
        "from pathlib import Path\n"
        "from training_offline import parallel\n"
        "def f(i):\n"
        "    return i * 2\n"
        f"print(list(parallel.run_all(f, [1, 2, 3], Path({str(REC)!r}), {{}}, jobs=2)))\n")
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    out = subprocess.run([sys.executable, str(script)], cwd=root, capture_output=True,
                         text=True, timeout=120, env=env, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "[2, 4, 6]"


def _grabcut_of(i: int) -> np.ndarray:
    from training_offline.refine import grabcut

    img = parallel.WORKER["images"][i]
    core = np.zeros(img.shape, bool)
    core[200:260, 420:500] = True  # a box around the car, GrabCut settles its outline
    return grabcut(img, core, (380, 170, 540, 290), iters=2)


def test_masks_do_not_depend_on_which_thread_made_them() -> None:
    items = [40, 60, 80, 100, 60, 40]
    one = list(parallel.run_all(_grabcut_of, items, REC, {}, jobs=1))
    two = list(parallel.run_all(_grabcut_of, items, REC, {}, jobs=2))
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a, b)
