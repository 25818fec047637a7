"""bench.label_ablation: which labels it reads, and one clear line when they are missing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.label_ablation import labels_of
from training_offline import masks_io


def _mask(v: int) -> np.ndarray:
    m = np.zeros((8, 10), bool)
    m[v, v] = True
    return m


def test_each_source_reads_its_own_labels(tmp_path: Path) -> None:
    (tmp_path / "train" / "superimpose").mkdir(parents=True)
    (tmp_path / "propagate" / "rec").mkdir(parents=True)
    sup_path = tmp_path / "train" / "superimpose" / "labels_rec.npz"
    masks_io.save_masks(sup_path, {1: _mask(1)}, (8, 10))
    masks_io.save_masks(tmp_path / "propagate" / "rec" / "masks.npz", {2: _mask(2)}, (8, 10))
    gt = [None, None, None, _mask(3)]
    sup = labels_of(tmp_path, "superimposed", "rec", gt)
    prop = labels_of(tmp_path, "propagated", "rec", gt)
    oracle = labels_of(tmp_path, "ground-truth", "rec", gt)
    assert list(sup) == [1] and sup[1][1, 1] and sup[1].sum() == 1
    assert list(prop) == [2] and prop[2][2, 2] and prop[2].sum() == 1
    assert list(oracle) == [3] and oracle[3][3, 3]


def test_missing_labels_name_the_file_and_the_fix(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as e:
        labels_of(tmp_path, "propagated", "rec", [])
    msg = str(e.value)
    assert "propagate/rec/masks.npz" in msg and "edge-train --work" in msg and "\n" not in msg
