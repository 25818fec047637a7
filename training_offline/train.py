"""Step 5, train: the two-class network from propagated masks, from scratch, CPU by default.

:func:`train_net` fits one :class:`~training_offline.model.DeepLabLite` to a list of samples
(cross-entropy, the dynamic class weighted, plus a soft Dice term for the small objects).
:func:`infer` gives its dynamic probability on full frames. The paper's procedure (one net per
object, every net inferred on every recording, the masks superimposed, a final net trained on
them) is composed from these two in :mod:`training_offline.pipeline`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray

from training_offline.dataset import AugmentParams, Sample, augment, normalise, resize_input
from training_offline.model import DeepLabLite, prob_dynamic

log = logging.getLogger(__name__)

U8 = NDArray[np.uint8]


@dataclass(frozen=True)
class TrainParams:
    input_w: int = 320
    input_h: int = 192
    width: int = 16
    steps: int = 600
    batch: int = 8
    view: float = 0.5  # training crops cover this fraction of the network's input
    lr: float = 3e-3
    dynamic_weight: float = 2.0
    dice_weight: float = 0.5
    mean: float = 0.5
    std: float = 0.25
    seed: int = 0
    threads: int = 1  # torch CPU threads; 0: torch's default (slow when the cores are busy)


def _device(name: str) -> torch.device:
    if name == "cuda" and not torch.cuda.is_available():
        from edge.errors import EdgeError

        raise EdgeError("--device cuda: no CUDA device is available to torch on this machine")
    return torch.device(name)


def train_net(samples: Sequence[Sample], p: TrainParams, device: str = "cpu",
              aug: AugmentParams | None = None,
              on_step: Callable[[int, float], None] | None = None) -> DeepLabLite:
    """A network fitted to ``samples`` (``p.steps`` steps of ``p.batch`` augmented crops)."""
    if not samples:
        raise ValueError("no training samples")
    if p.threads > 0:
        torch.set_num_threads(p.threads)
    torch.manual_seed(p.seed)
    rng = np.random.default_rng(p.seed)
    dev = _device(device)
    aug = aug or AugmentParams()
    net = DeepLabLite(p.width).to(dev)
    opt = torch.optim.AdamW(net.parameters(), lr=p.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=p.lr, total_steps=p.steps,
                                                pct_start=0.15)
    class_weight = torch.tensor([1.0, p.dynamic_weight], device=dev)
    crop_w = max(16, round(p.input_w * p.view / 16) * 16)
    crop_h = max(16, round(p.input_h * p.view / 16) * 16)
    net.train()
    t0 = time.perf_counter()
    for step in range(p.steps):
        idx = rng.integers(len(samples), size=p.batch)
        pairs = [augment(samples[int(i)], crop_w, crop_h, rng, aug, crop_w / p.input_w)
                 for i in idx]
        x = torch.from_numpy(normalise(np.stack([a for a, _ in pairs]), p.mean, p.std)).to(dev)
        y = torch.from_numpy(np.stack([m for _, m in pairs]).astype(np.int64)).to(dev)
        logits = net(x)
        ce = F.cross_entropy(logits, y, weight=class_weight)
        prob = torch.softmax(logits, dim=1)[:, 1]
        yf = y.float()
        inter = (prob * yf).sum(dim=(1, 2))
        dice = 1 - (2 * inter + 1) / (prob.sum(dim=(1, 2)) + yf.sum(dim=(1, 2)) + 1)
        loss = ce + p.dice_weight * dice.mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if on_step is not None:
            on_step(step, float(loss.item()))
    log.debug("trained %d steps in %.1f s", p.steps, time.perf_counter() - t0)
    return net.eval().cpu()


@torch.no_grad()
def infer(net: DeepLabLite, images: Sequence[U8], p: TrainParams, batch: int = 8,
          levels: int = 1) -> list[NDArray[np.float32]]:
    """Dynamic probability of each full-size grey image (resized in, upsampled out), the most
    over ``levels`` pyramid levels (:func:`~training_offline.model.prob_dynamic`)."""
    import cv2

    net.eval()
    out: list[NDArray[np.float32]] = []
    for k in range(0, len(images), batch):
        chunk = images[k:k + batch]
        small = np.stack([resize_input(im, p.input_w, p.input_h) for im in chunk])
        x = torch.from_numpy(normalise(small, p.mean, p.std))
        prob = prob_dynamic(net, x, levels)[:, 0].numpy()
        for im, pr in zip(chunk, prob, strict=True):
            out.append(np.asarray(cv2.resize(pr, (im.shape[1], im.shape[0]),
                                              interpolation=cv2.INTER_LINEAR), np.float32))
    return out
