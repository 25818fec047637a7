"""The training procedures of fit(): what each trains and what it leaves in the work folder."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from training_offline.fit import fit
from training_offline.pipeline import RecordingResult, TrainerConfig

RECORDINGS = Path(__file__).resolve().parents[2] / "recordings"


def _results(n: int = 6) -> list[RecordingResult]:
    out = []
    for name in ("easy_car", "easy_dragon"):
        mask = np.zeros((480, 752), bool)
        mask[200:260, 300:380] = True  # a label; what it covers does not matter here
        out.append(RecordingResult(name, RECORDINGS / name, name, n,
                                   {i: mask for i in range(n)}, {}))
    return out


TINY = TrainerConfig(steps_per_object=2, steps_final=2, input_w=64, input_h=64, width=8)


def _quiet(step: str, rec: str, done: int, total: int) -> None:
    pass


def test_the_default_procedure_is_union_and_trains_one_net(tmp_path: Path) -> None:
    assert TINY.procedure == "union"
    _, info = fit(_results(), ["a", "b"], TINY, tmp_path, _quiet)
    assert info["procedure"] == "union" and info["samples"] == 12  # every labelled frame
    files = sorted(p.name for p in (tmp_path / "train" / "union").rglob("*") if p.is_file())
    assert "final.pt" in files
    assert not [f for f in files if f.startswith(("object_", "labels_"))], files


def test_superimpose_trains_a_net_per_recording_and_saves_their_labels(tmp_path: Path) -> None:
    _, info = fit(_results(), ["a", "b"], dataclasses.replace(TINY, procedure="superimpose"),
                  tmp_path, _quiet)
    assert info["procedure"] == "superimpose"
    assert set(info["superimposed_label_px"]) == {"easy_car", "easy_dragon"}
    files = {p.name for p in (tmp_path / "train" / "superimpose").rglob("*") if p.is_file()}
    assert {"object_easy_car.pt", "object_easy_dragon.pt", "labels_easy_car.npz",
            "labels_easy_dragon.npz", "final.pt"} <= files, files
    # the final net learnt from every frame of both recordings (a frame no net fired on is a
    # sample of the static world)
    assert info["samples"] == 12
