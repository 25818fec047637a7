"""Step 5, the training procedure over all recordings.

* ``superimpose`` (the paper): one network per recording, trained on its propagated masks; every
  network inferred on every frame of every recording; per frame the inferred masks superimposed
  (their union); the final network trained on all of them. An object that is still in one
  recording but moved in another is then labelled in both, and each net's inference is a
  smoothed version of the labels it learnt from.
* ``union`` (the default): one network trained on the propagated masks of all recordings.

Which is better depends on what the final net is shown. Without the object pasted in close up
(:mod:`training_offline.enlarge`), superimpose won: its wider labels made the close objects'
recall. With it, the paste magnifies whatever the label holds, and the tighter propagated masks
won (mean unseen IoU 0.750 against 0.725 over seeds 0-4, worst seed 0.732 against 0.704,
static_book false-positive area 17 % against 21 %; BENCHMARKS.md, 2026-12-25). With one
recording the two are the same.

The result is cached in ``WORK/train/<procedure>/`` under the key of its inputs.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from training_offline import masks_io
from training_offline.dataset import AugmentParams, Sample
from training_offline.distractors import DistractorParams
from training_offline.enlarge import EnlargeParams
from training_offline.model import DeepLabLite
from training_offline.pipeline import (
    BoolMap,
    Progress,
    RecordingResult,
    TrainerConfig,
    all_frames,
    samples_of,
)
from training_offline.train import TrainParams, infer, train_net
from training_offline.workdir import StepDir, code_key, stable_key


def train_params(cfg: TrainerConfig, steps: int, seed_offset: int = 0) -> TrainParams:
    """A per-object net's training parameters (and the network's shape and input)."""
    return TrainParams(input_w=cfg.input_w, input_h=cfg.input_h, width=cfg.width, steps=steps,
                       seed=cfg.seed + seed_offset)


def final_params(cfg: TrainerConfig, steps: int | None = None) -> TrainParams:
    """The final net's: ``steps`` (default ``cfg.steps_final``), its dynamic-class weight."""
    return dataclasses.replace(train_params(cfg, cfg.steps_final if steps is None else steps),
                               dynamic_weight=cfg.final_dynamic_weight)


def augment_params(cfg: TrainerConfig, final: bool = False) -> AugmentParams:
    """The crops' augmentation. Only the ``final`` net's get the enlarged object: the per-object
    nets label the training recordings, whose objects they see at their recorded size."""
    return AugmentParams(
        distractors=DistractorParams(p=cfg.distractors) if cfg.distractors > 0 else None,
        enlarge=EnlargeParams(p=cfg.enlarge) if final and cfg.enlarge > 0 else None)


def _save_net(net: DeepLabLite, path: Path) -> None:
    tmp = path.with_name(path.name + ".part")
    torch.save(net.state_dict(), tmp)
    tmp.replace(path)


def _load_net(path: Path, width: int) -> DeepLabLite:
    net = DeepLabLite(width)
    net.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
    return net.eval()


def fit(results: list[RecordingResult], mask_keys: list[str], cfg: TrainerConfig, work: Path,
        progress: Progress) -> tuple[DeepLabLite, dict[str, Any]]:
    """The final network and what was done (seconds, steps, label pixels)."""
    params = {"procedure": cfg.procedure, "masks": mask_keys, "device": cfg.device,
              "steps_per_object": cfg.steps_per_object, "steps_final": cfg.steps_final,
              "final_dynamic_weight": cfg.final_dynamic_weight,
              "net": [cfg.input_w, cfg.input_h, cfg.width, cfg.seed],
              "distractors": cfg.distractors, "enlarge": cfg.enlarge,
              "code": code_key("training_offline.train", "training_offline.model",
                               "training_offline.dataset", "training_offline.distractors",
                               "training_offline.enlarge",
                               "training_offline.fit")}
    step = StepDir(work / "train", cfg.procedure, stable_key("train", params), params)
    final_path = step.path / "final.pt"
    if step.done():
        return _load_net(final_path, cfg.width), step.summary()
    out = step.start()
    t0 = time.perf_counter()
    labels: list[dict[int, BoolMap]] = [dict(r.masks) for r in results]
    aug = augment_params(cfg)
    info: dict[str, Any] = {"procedure": cfg.procedure}
    if cfg.procedure == "superimpose" and len(results) > 1:
        frames = [all_frames(r) for r in results]
        # the paper: the final net learns from the superimposed *inferred* masks of the
        # per-object nets (on every frame of every recording), not from the propagated ones
        labels = [{} for _ in results]
        for k, r in enumerate(results):
            p = train_params(cfg, cfg.steps_per_object, 1 + k)
            def tick(s: int, _loss: float, n: str = r.name, t: int = p.steps) -> None:
                progress(f"train {n}", "", s + 1, t)

            net = train_net(samples_of(r, r.masks), p, cfg.device, aug=aug, on_step=tick)
            _save_net(net, out / f"object_{r.name}.pt")
            for j, imgs in enumerate(frames):
                superimpose(labels[j], infer(net, imgs, p), cfg.threshold)
        info["superimposed_label_px"] = {
            r.name: int(sum(int(m.sum()) for m in lab.values()))
            for r, lab in zip(results, labels, strict=True)}
        for r, lab in zip(results, labels, strict=True):
            shape = next(iter(r.masks.values())).shape if r.masks else (1, 1)
            masks_io.save_masks(out / f"labels_{r.name}.npz", lab, (shape[0], shape[1]))
    samples: list[Sample] = []
    for r, lab in zip(results, labels, strict=True):
        samples.extend(samples_of(r, lab))
    p = final_params(cfg)
    net = train_net(samples, p, cfg.device, aug=augment_params(cfg, final=True),
                    on_step=lambda s, _l: progress("train final", "", s + 1, p.steps))
    _save_net(net, final_path)
    info.update({"seconds": round(time.perf_counter() - t0, 1), "samples": len(samples),
                 "train_params": dataclasses.asdict(p)})
    step.finish(info)
    return net, info


def superimpose(labels: dict[int, BoolMap], probs: list[NDArray[np.float32]],
                threshold: float) -> None:
    """Add one net's inferred masks (``probs[i] > threshold`` on frame ``i``) to ``labels`` by
    union. A frame where no net fires keeps an empty mask: it is a sample of the static world,
    not a frame without a label."""
    for i, pr in enumerate(probs):
        m = pr > threshold
        labels[i] = labels[i] | m if i in labels else m


def mask_pixels(masks: dict[int, BoolMap]) -> NDArray[np.int64]:
    return np.array([int(m.sum()) for m in masks.values()], np.int64)
