"""What the final network's labels are worth: train it on one source of labels, measure it unseen.

    python -m bench.label_ablation WORK --labels superimposed|propagated|ground-truth \
        [--train easy_dragon easy_dromedary easy_car] [--evaluate hard_car ...] [--steps 700] \
        [--seed S] [--final-dynamic-weight W] [--enlarge P] [--distractors P]

``WORK`` is an ``edge-train --work`` folder of the training recordings. The final network is
trained as :mod:`training_offline.fit` trains it (same parameters and augmentation), on

* ``superimposed``: the per-object nets' superimposed inferences the trainer saved
  (``WORK/train/superimpose/labels_REC.npz``; what the default procedure trains on),
* ``propagated``: the propagated masks (``WORK/propagate/REC/masks.npz``; the ``union`` procedure),
* ``ground-truth``: the recordings' ground-truth masks. This is an oracle, for measuring only: it
  says how far better labels could take the network. The trainer itself never reads them.

It prints one JSON line: the labels' IoU against the ground truth per training recording, the
network's IoU on every 4th frame of each evaluated recording (over the exported graph's pyramid),
the false-positive area on those without a dynamic object, and their mean.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from bench.trainer_eval import ground_truth, iou, network_metrics
from training_offline import masks_io
from training_offline.dataset import Sample
from training_offline.export import export_fp32, onnx_infer, session
from training_offline.fit import augment_params, final_params, train_params
from training_offline.pipeline import BoolMap, TrainerConfig

TRAIN = ("easy_dragon", "easy_dromedary", "easy_car")
EVALUATE = ("hard_car", "hard_dragon", "hard_dromedary", "veryhard_car", "veryhard_dragon",
            "veryhard_dromedary", "staticcam_dragon", "static_book")


def labels_of(work: Path, source: str, name: str, gt: list[BoolMap | None]
              ) -> dict[int, BoolMap]:
    if source == "ground-truth":
        return {i: g for i, g in enumerate(gt) if g is not None}
    path = (work / "train" / "superimpose" / f"labels_{name}.npz" if source == "superimposed"
            else work / "propagate" / name / "masks.npz")
    if not path.is_file():
        raise SystemExit(f"error: {path}: no {source} labels (run edge-train --work {work})")
    return masks_io.load_masks(path)


def measure(onnx: Path, recordings: Sequence[Path], cfg: TrainerConfig, every: int = 4
            ) -> dict[str, dict[str, float]]:
    """Per recording ``{"iou": ...}``, or ``{"fp_area": ...}`` where nothing is dynamic
    (:func:`bench.trainer_eval.network_metrics` over every ``every``-th frame)."""
    p = train_params(cfg, 1)
    sess = session(onnx, 1)

    def segment(im: np.ndarray) -> BoolMap:
        return np.asarray(onnx_infer(sess, [im], p)[0] > cfg.threshold, bool)

    out: dict[str, dict[str, float]] = {}
    for rec in recordings:
        res = network_metrics(segment, rec, every)
        key = "iou" if res["iou"] is not None else "fp_area"
        out[rec.name] = {key: round(float(res[key]), 3)}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.label_ablation", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("work", type=Path, help="an edge-train --work folder")
    ap.add_argument("--labels", choices=("superimposed", "propagated", "ground-truth"),
                    default="superimposed")
    ap.add_argument("--recordings", type=Path, default=Path("recordings"))
    ap.add_argument("--train", nargs="+", default=list(TRAIN))
    ap.add_argument("--evaluate", nargs="+", default=list(EVALUATE))
    ap.add_argument("--steps", type=int, default=TrainerConfig().steps_final)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--final-dynamic-weight", type=float,
                    default=TrainerConfig().final_dynamic_weight)
    ap.add_argument("--enlarge", type=float, default=TrainerConfig().enlarge,
                    help="share of the crops with the object pasted in close up (0: off)")
    ap.add_argument("--distractors", type=float, default=TrainerConfig().distractors,
                    help="share of the crops with static distractors pasted in (0: off)")
    a = ap.parse_args(argv)
    from training_offline.train import train_net

    cfg = TrainerConfig(seed=a.seed, final_dynamic_weight=a.final_dynamic_weight,
                        enlarge=a.enlarge, distractors=a.distractors)
    samples: list[Sample] = []
    label_iou: dict[str, float] = {}
    for name in a.train:
        gt, images, _ = ground_truth(a.recordings / name)
        lab = labels_of(a.work, a.labels, name, gt)
        label_iou[name] = round(float(np.mean(
            [iou(m, g) for i, m in lab.items() if (g := gt[i]) is not None])), 3)
        samples.extend(Sample(images[i], m) for i, m in sorted(lab.items()))
    p = final_params(cfg, a.steps)
    net = train_net(samples, p, cfg.device, aug=augment_params(cfg, final=True))
    with tempfile.TemporaryDirectory() as td:
        onnx = Path(td) / "final.onnx"
        export_fp32(net, p, onnx, levels=cfg.pyramid_levels)
        res = measure(onnx, [a.recordings / n for n in a.evaluate], cfg)
    moving = [v["iou"] for v in res.values() if "iou" in v]
    print(json.dumps({"labels": a.labels, "seed": a.seed, "steps": a.steps,
                      "final_dynamic_weight": a.final_dynamic_weight, "enlarge": a.enlarge,
                      "distractors": a.distractors,
                      "label_iou": label_iou, "network": res,
                      "mean_iou_moving": round(float(np.mean(moving)), 3) if moving else None}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
