"""The trainer, step by step: recordings -> harvest -> windows -> refine -> propagate -> train
-> export. Each step reads the previous step's files and writes its own under ``WORK/<step>/``
(:mod:`training_offline.workdir`), so a rerun reuses every finished step whose inputs did not
change, and a person can open every intermediate: S curves, boxes, masks, overlays, contact
sheets.

Nothing here reads ground truth: frames come through :class:`~training_offline.frames.LeftImages`
(images only), labels from the SLAM's outlier logs.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from edge.errors import EdgeError
from training_offline import masks_io
from training_offline.dataset import Sample
from training_offline.frames import LeftImages
from training_offline.harvest import (
    Harvest,
    HarvestError,
    check_initialised,
    default_grid_px,
    default_min_runs,
    harvest_features,
    merge_runs,
    read_logs,
    run_slam,
)
from training_offline.motion import label_motion
from training_offline.parallel import jobs_for
from training_offline.propagate import (
    PropagateParams,
    propagate_vote_in,
    select_anchors,
    vote_sources,
)
from training_offline.refine import (
    Event,
    RefineParams,
    frames_at,
    group_events,
    refine_events,
)
from training_offline.windows import WindowParams, score_windows
from training_offline.workdir import (
    StepDir,
    code_key,
    package_key,
    recording_fingerprint,
    save_npz,
    stable_key,
    write_json,
)

log = logging.getLogger(__name__)

BoolMap = NDArray[np.bool_]
#: progress callback: (step name, recording or "", done, total)
Progress = Callable[[str, str, int, int], None]


class TrainerError(EdgeError):
    """A recording cannot teach the trainer anything (one clear line)."""


@dataclass(frozen=True)
class TrainerConfig:
    """Everything that decides the result (written next to it)."""

    runs: int = 5
    jobs: int = 0  # 0: the number of CPU cores
    harvest_feature_scale: float = 2.0  # labelling runs' keypoints / the runtime's default
    min_runs: int | None = None  # None: a majority of the runs
    motion_gap_at_30hz: int = 9  # frames over which an outlier's motion is checked (6 at 20 Hz)
    motion_px_1280: float = 3.0  # ... and the residual that counts as moving, at 1280 px wide
    windows: WindowParams = field(default_factory=lambda: WindowParams(pool=5,
                                                                        min_outliers_now=4))
    refine: RefineParams = field(default_factory=RefineParams)
    propagate: PropagateParams = field(default_factory=PropagateParams)
    propagate_spacing_at_30hz: int = 45  # one vote source per 1.5 s of the anchors' span
    #: "union" or "superimpose" (the paper): training_offline.fit says what each does and why
    #: union is the default
    procedure: str = "union"
    steps_per_object: int = 300
    steps_final: int = 700
    #: the final net's loss weight of the dynamic class (the per-object nets': TrainParams'
    #: 2.0). 4 made the final net on superimposed labels steadier across seeds (9 paired
    #: seeds: worst unseen IoU 0.51 -> 0.66, 7 of 9 better) but not a single recording's net
    #: (held-out robot: lower IoU, more false positives): so 2 by default (BENCHMARKS.md)
    final_dynamic_weight: float = 2.0
    device: str = "cpu"
    threshold: float = 0.5
    int8: bool = True
    input_w: int = 320
    input_h: int = 192
    width: int = 16
    #: the exported graph runs the network on the image and on it halved ``pyramid_levels - 1``
    #: times, and keeps the most probable (model.prob_dynamic): objects closer than in training
    pyramid_levels: int = 3
    #: share of the training crops given pasted static distractors (training_offline.
    #: distractors; 0: none). Fewer false positives on unfamiliar static things, at a cost in
    #: recall on unseen views of the objects (BENCHMARKS.md): off by default
    distractors: float = 0.0
    #: share of the final net's training crops given the recording's own object pasted in,
    #: magnified (training_offline.enlarge; 0: none): an object met closer than it was recorded
    #: is found, and far steadier across seeds (BENCHMARKS.md, 2026-12-22)
    enlarge: float = 0.5
    seed: int = 0

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


MIN_FRAMES = 30


@dataclass
class RecordingResult:
    """What the mask-creation steps made of one recording."""

    name: str
    path: Path
    fingerprint: str
    n_frames: int
    masks: dict[int, BoolMap]
    summary: dict[str, Any]


def _noop(step: str, rec: str, done: int, total: int) -> None:
    pass


@contextmanager
def _images(path: Path) -> Iterator[LeftImages]:
    imgs = LeftImages(path)
    try:
        yield imgs
    finally:
        imgs.close()


def unique_names(recordings: list[Path]) -> list[str]:
    names: list[str] = []
    for r in recordings:
        base = r.resolve().name or "recording"
        name, k = base, 2
        while name in names:
            name, k = f"{base}-{k}", k + 1
        names.append(name)
    return names


# -- steps 1-4: one recording -> masks ---------------------------------------------------------
def harvest_step(rec: Path, name: str, fp: str, work: Path, cfg: TrainerConfig,
                 progress: Progress, features: int) -> tuple[Harvest, str]:
    """Step 1; ``features``: the labelling runs' keypoint budget (:func:`harvest_features`)."""
    runs = cfg.runs
    min_runs = cfg.min_runs or default_min_runs(runs)
    params = {"runs": runs, "min_runs": min_runs, "recording": fp, "features": features,
              "code": code_key("training_offline.harvest", "edge.record.outlier_log"),
              "slam": package_key("edge.slam", "edge.features")}
    step = StepDir(work / "harvest", name, stable_key("harvest", params), params)
    merged = step.path / "merged.npz"
    if step.done():
        with np.load(merged) as z:
            return Harvest.from_arrays(dict(z)), step.key
    out = step.start()
    jobs = cfg.jobs or os.cpu_count() or 1
    done = [0]

    def tick(_r: int) -> None:
        done[0] += 1
        progress("harvest", name, done[0], runs)

    progress("harvest", name, 0, runs)
    paths = run_slam(rec, out, runs, min(jobs, runs), tick, features)
    logs, K, w, h = read_logs(paths)
    check_initialised(logs, rec)
    hv = merge_runs(logs, K, w, h, min_runs, default_grid_px(w))
    save_npz(merged, **hv.to_arrays())
    tracked = int(hv.tracked().sum())
    step.finish({"frames": len(hv), "tracked": tracked, "points": int(hv.xy.shape[0]),
                 "outliers": int((~hv.inlier).sum()), "runs": runs, "min_runs": min_runs})
    return hv, step.key


def windows_step(hv: Harvest, hv_key: str, rec: Path, name: str, work: Path,
                 cfg: TrainerConfig, progress: Progress) -> tuple[NDArray[np.int64],
                                                              NDArray[np.bool_], str]:
    params = {"windows": dataclasses.asdict(cfg.windows), "motion_px_1280": cfg.motion_px_1280,
              "motion_gap_at_30hz": cfg.motion_gap_at_30hz,
              "harvest": hv_key,
              "code": code_key("training_offline.windows", "training_offline.motion")}
    step = StepDir(work / "windows", name, stable_key("windows", params), params)
    f = step.path / "windows.npz"
    if step.done():
        with np.load(f) as z:
            return np.asarray(z["dynamic"]), np.asarray(z["moving"], bool), step.key
    out = step.start()
    progress("windows", name, 0, 1)
    with _images(rec) as imgs:
        thr = cfg.motion_px_1280 * max(hv.width / 1280.0, 0.5)
        moving = label_motion(hv, imgs.__getitem__,
                              frames_at(imgs.rate_hz, cfg.motion_gap_at_30hz), thr)
    scores = score_windows(hv, cfg.windows, moving)
    dynamic = scores.dynamic()
    save_npz(f, dynamic=dynamic, moving=moving, min_S=scores.min_S, boxes=scores.boxes,
             S=scores.S, fired=scores.fired)
    fired_frames = np.zeros(len(hv), bool)
    fired_frames[dynamic[:, 0]] = True
    masks_io.write_png(out / "S_over_time.png", masks_io.plot_curve(
        scores.min_S, cfg.windows.s_max,
        f"{name}: smallest outlier score S per frame (red line: S_max = {cfg.windows.s_max}; "
        "ticks: windows fired)", fired_frames))
    finite = scores.min_S[np.isfinite(scores.min_S)]
    summary = {"windows_scored": int(scores.boxes.shape[0]), "windows_fired": len(dynamic),
               "frames_fired": sorted({int(i) for i in dynamic[:, 0]}),
               "smallest_S": float(finite.min()) if finite.size else None,
               "moving_outliers": int((moving & ~hv.inlier).sum())}
    step.finish(summary)
    progress("windows", name, 1, 1)
    return dynamic, moving, step.key


def refine_step(hv: Harvest, dynamic: NDArray[np.int64], moving: NDArray[np.bool_],
                win_key: str, rec: Path, name: str, work: Path, cfg: TrainerConfig,
                progress: Progress) -> tuple[dict[int, BoolMap], list[Event], str]:
    params = {"refine": dataclasses.asdict(cfg.refine), "windows": win_key,
              "code": code_key("training_offline.refine", "training_offline.motion",
                               "training_offline.propagate")}
    step = StepDir(work / "refine", name, stable_key("refine", params), params)
    f = step.path / "anchors.npz"
    if step.done():
        events = [Event({int(k): tuple(v) for k, v in e["boxes"].items()},
                        {int(k): int(v) for k, v in e["support"].items()})
                  for e in json.loads((step.path / "events.json").read_text())]
        return masks_io.load_masks(f), events, step.key
    out = step.start()
    events = group_events(dynamic, cfg.windows.gap)
    anchors: dict[int, BoolMap] = {}
    support: dict[int, int] = {}
    progress("refine", name, 0, len(events))
    refine_events(hv, rec, events, cfg.refine, moving, jobs_for(cfg.jobs, len(events)),
                  lambda k: progress("refine", name, k, len(events)))
    for ev in events:
        for i, m in select_anchors(ev.masks, min_votes=2, evidence=ev.evidence).items():
            anchors[i] = anchors[i] | m if i in anchors else m
            support[i] = support.get(i, 0) + ev.evidence.get(i, 0)
    # and across events: one object seldom changes size much within a recording; of the
    # groups of agreeing masks, the one on the SLAM's moving outliers
    anchors = select_anchors(anchors, evidence=support, min_evidence=cfg.refine.min_evidence)
    with _images(rec) as imgs:
        tiles = [masks_io.overlay(imgs[i], m, [ev.box_near(i) for ev in events
                                               if i in ev.masks], f"{name} #{i}")
                 for i, m in sorted(anchors.items())]
    masks_io.save_masks(f, anchors, (hv.height, hv.width))
    write_json(out / "events.json", [
        {"central": ev.central, "boxes": {str(i): list(b) for i, b in ev.boxes.items()},
         "support": {str(i): s for i, s in ev.support.items()},
         "refined_frames": sorted(ev.masks),
         "evidence": {str(i): n for i, n in sorted(ev.evidence.items())}} for ev in events])
    if tiles:
        masks_io.write_png(out / "refined.png", masks_io.contact_sheet(tiles))
    step.finish({"events": len(events), "anchor_frames": sorted(anchors)})
    return anchors, events, step.key


def propagate_step(hv: Harvest, anchors: dict[int, BoolMap], ref_key: str, rec: Path,
                   name: str, work: Path, cfg: TrainerConfig, progress: Progress,
                   spacing: int) -> tuple[dict[int, BoolMap], str]:
    """Step 4; ``spacing``: frames per vote source over the anchors' span."""
    params = {"propagate": dataclasses.asdict(cfg.propagate), "refine": ref_key,
              "spacing_at_30hz": cfg.propagate_spacing_at_30hz,
              "code": code_key("training_offline.propagate", "training_offline.refine",
                               "training_offline.motion")}
    step = StepDir(work / "propagate", name, stable_key("propagate", params), params)
    f = step.path / "masks.npz"
    if step.done():
        return masks_io.load_masks(f), step.key
    out = step.start()
    n = len(hv)
    sources = 5
    total = len(vote_sources(anchors, sources, spacing))
    progress("propagate", name, 0, total)
    masks = propagate_vote_in(rec, anchors, n, cfg.propagate, sources,
                              jobs_for(cfg.jobs, total),
                              lambda k: progress("propagate", name, k, total), spacing)
    with _images(rec) as imgs:
        picks = np.linspace(0, n - 1, min(n, 24)).round().astype(int)
        tiles = [masks_io.overlay(imgs[int(i)], masks.get(int(i)), [], f"{name} #{i}")
                 for i in picks]
    masks_io.save_masks(f, masks, (hv.height, hv.width))
    masks_io.write_png(out / "contact_sheet.png", masks_io.contact_sheet(tiles))
    progress("propagate", name, total, total)
    step.finish({"frames": n, "masked_frames": len(masks)})
    return masks, step.key


def masks_for_recording(rec: Path, name: str, work: Path, cfg: TrainerConfig,
                        progress: Progress = _noop) -> tuple[RecordingResult, str]:
    """Steps 1-4 for one recording: its propagated masks (and the last step's key)."""
    fp = recording_fingerprint(rec)
    with _images(rec) as imgs:
        n = len(imgs)
        features = harvest_features(imgs.width, imgs.height, cfg.harvest_feature_scale)
        spacing = frames_at(imgs.rate_hz, cfg.propagate_spacing_at_30hz)
    if n < MIN_FRAMES:
        raise TrainerError(f"{rec}: {n} frames; the trainer needs at least {MIN_FRAMES} (the "
                           "object still, then moving)")
    try:
        hv, k1 = harvest_step(rec, name, fp, work, cfg, progress, features)
    except HarvestError as e:
        raise TrainerError(str(e)) from None
    dynamic, moving, k2 = windows_step(hv, k1, rec, name, work, cfg, progress)
    if len(dynamic) == 0:
        s = StepDir(work / "windows", name, k2, {}).summary()
        smallest = s.get("smallest_S")
        seen = "no window had enough labels to score" if smallest is None else \
            f"the smallest S seen was {smallest:.3f}"
        raise TrainerError(
            f"{rec}: no dynamic window found ({seen}; the threshold S_max is "
            f"{cfg.windows.s_max}): does an object the SLAM has mapped start to move in it? "
            f"(S curve: {work / 'windows' / name / 'S_over_time.png'})")
    anchors, events, k3 = refine_step(hv, dynamic, moving, k2, rec, name, work, cfg, progress)
    if not anchors:
        raise TrainerError(
            f"{rec}: {len(events)} dynamic window group(s) found, but the motion check found "
            "no moving object in any of them (see "
            f"{work / 'windows' / name / 'S_over_time.png'})")
    masks, k4 = propagate_step(hv, anchors, k3, rec, name, work, cfg, progress, spacing)
    summary = {"frames": n, "tracked": int(hv.tracked().sum()),
               "windows_fired": len(dynamic), "events": len(events),
               "anchor_frames": sorted(anchors), "masked_frames": len(masks)}
    return RecordingResult(name, rec, fp, n, masks, summary), k4


# -- steps 5-6: masks -> network -> ONNX -------------------------------------------------------
def samples_of(res: RecordingResult, masks: dict[int, BoolMap]) -> list[Sample]:
    with _images(res.path) as imgs:
        return [Sample(imgs[i].copy(), m) for i, m in sorted(masks.items())]


def all_frames(res: RecordingResult) -> list[NDArray[np.uint8]]:
    with _images(res.path) as imgs:
        return [imgs[i].copy() for i in range(res.n_frames)]


def timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    t = time.perf_counter()
    return fn(), time.perf_counter() - t
