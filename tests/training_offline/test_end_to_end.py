"""edge-train end to end on one committed recording, with its ground truth removed first:
the trainer must not need it. Then, and only then, the ground truth of the original measures
each step (the windows fire once the object moves, the masks cover it), the rerun reuses every
finished step, and the exported model follows the contract."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import pytest

from bench import trainer_eval
from training_offline.cli import main
from training_offline.workdir import file_sha256

REC = Path(__file__).resolve().parents[2] / "recordings" / "easy_car"


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path, float]:
    d = tmp_path_factory.mktemp("e2e")
    rec = d / "easy_car"
    shutil.copytree(REC, rec)
    for gt in ("masks.bin", "masks.csv", "groundtruth.txt"):
        (rec / gt).unlink()
    out, work = d / "models" / "car.onnx", d / "work"
    args = [str(rec), "--out", str(out), "--work", str(work), "--runs", "2",
            "--steps", "30", "--steps-per-object", "5"]
    t = time.perf_counter()
    assert main(args) == 0
    first = time.perf_counter() - t
    return rec, out, work, first


@pytest.mark.slow
def test_steps_against_ground_truth(trained: tuple[Path, Path, Path, float]) -> None:
    _, _, work, _ = trained
    m = trainer_eval.step_metrics(work, "easy_car", REC)
    onset = m["first_moving_frame"]
    w = m["windows"]
    assert w["frames_hit"] > 0
    # the SLAM is not deterministic (its mapping thread): a stray early window may fire, but
    # most fire once the object moves (the 5 pooled frames reach 4 frames ahead)
    assert w["frames_fired_before_motion"] <= w["frames_fired"] // 3, (w, onset)
    assert m["refined_iou"] > 0.5
    assert m["propagated_frames"] == m["frames"]
    assert m["propagated_iou"]["all"] > 0.45
    assert m["propagated_iou"]["before_motion"] > 0.4  # the still object is masked too
    for f in ("windows/easy_car/S_over_time.png", "refine/easy_car/refined.png",
              "propagate/easy_car/contact_sheet.png"):
        assert (work / f).stat().st_size > 1000, f


@pytest.mark.slow
def test_model_files_and_manifest(trained: tuple[Path, Path, Path, float]) -> None:
    rec, out, _, _ = trained
    man = json.loads(out.with_suffix(".json").read_text())
    assert man["format"] == "edge.mask-model/1"
    assert man["files"]["fp32"]["sha256"] == file_sha256(out)
    int8 = out.with_name("car.int8.onnx")
    assert man["files"]["int8"]["sha256"] == file_sha256(int8)
    assert man["metrics"]["onnx_vs_torch_max_abs_diff"] < 1e-3  # over the 3-level pyramid
    assert man["output"]["pyramid_levels"] == 3
    assert man["latency_ms"]["fp32"] > 0 and man["latency_ms"]["int8"] > 0
    assert man["training"]["recordings"][0]["frames_sha256"] == file_sha256(rec / "frames.bin")
    assert man["training"]["recordings"][0]["masked_frames"] == 120


@pytest.mark.slow
def test_rerun_reuses_finished_steps(trained: tuple[Path, Path, Path, float],
                                     capsys: pytest.CaptureFixture[str]) -> None:
    rec, out, work, first = trained
    marks = sorted(work.glob("*/*/step.json"))
    before = {p: p.stat().st_mtime_ns for p in marks}
    t = time.perf_counter()
    assert main([str(rec), "--out", str(out), "--work", str(work), "--runs", "2",
                 "--steps", "30", "--steps-per-object", "5"]) == 0
    again = time.perf_counter() - t
    assert {p: p.stat().st_mtime_ns for p in marks} == before
    assert again < first
    assert "trained car-" in capsys.readouterr().out


@pytest.mark.slow
def test_another_seed_trains_again_and_reuses_the_mask_steps(
        trained: tuple[Path, Path, Path, float], tmp_path: Path) -> None:
    rec, out, work, _ = trained
    masks = sorted(p for p in work.glob("*/*/step.json") if p.parts[-3] != "train")
    before = {p: p.stat().st_mtime_ns for p in masks}
    out2 = tmp_path / "car_seed1.onnx"
    assert main([str(rec), "--out", str(out2), "--work", str(work), "--runs", "2",
                 "--steps", "30", "--steps-per-object", "5", "--seed", "1", "--no-int8"]) == 0
    assert {p: p.stat().st_mtime_ns for p in masks} == before  # harvest..propagate reused
    assert file_sha256(out2) != file_sha256(out)  # but another network
    man = json.loads(out2.with_suffix(".json").read_text())
    assert man["training"]["config"]["seed"] == 1


@pytest.mark.slow
def test_requantise_makes_a_loadable_int8_and_keeps_the_manifest_honest(
        trained: tuple[Path, Path, Path, float], tmp_path: Path) -> None:
    from edge.mask.manifest import load_manifest
    from edge.mask.model import OnnxMask
    from training_offline.requantise import main as requantise_main

    _, out, _, _ = trained
    folder = tmp_path / "m"
    shutil.copytree(out.parent, folder)
    path = folder / "car.json"
    man = json.loads(path.read_text())
    man["metrics"].setdefault("evaluation", {})["elsewhere"] = {"iou_fp32": 0.5, "iou_int8": 0.4,
                                                                "fp_area_int8": 0.1}
    path.write_text(json.dumps(man))
    fp32_sha = man["files"]["fp32"]["sha256"]
    gt_rec = REC  # the same recording with its ground truth, to measure on
    assert requantise_main([str(path), "--evaluate", str(gt_rec)]) == 0
    new = json.loads(path.read_text())
    assert new["files"]["fp32"]["sha256"] == fp32_sha and new["model_id"] == man["model_id"]
    assert new["files"]["int8"]["sha256"] == file_sha256(folder / "car.int8.onnx")
    ev = new["metrics"]["evaluation"]
    assert ev["elsewhere"] == {"iou_fp32": 0.5}  # the old int8 figures described another file
    row = ev[str(gt_rec)]  # keyed as the trainer keys its --evaluate recordings
    assert abs(row["iou_fp32"] - row["iou_int8"]) < 0.05
    net = OnnxMask(load_manifest(path), precision="int8")  # the runtime accepts it
    assert net.precision == "int8"
    # a changed fp32 file is refused, the model left as it was
    (folder / "car.onnx").write_bytes((folder / "car.onnx").read_bytes() + b"\0")
    before = path.read_text()
    assert requantise_main([str(path)]) == 2
    assert path.read_text() == before
