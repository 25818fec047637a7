"""Measure the trainer against ground truth: each mask-creation step and the exported network.

The trainer never reads ground truth; this module does, after the fact, from a finished work
folder and the recordings' own masks (rectified like the images the trainer saw).

Definitions (per recording):

* windows: frames with a fired window; of those, frames where one touches the object, frames
  fired before the object moves, windows that touch no object pixel;
* box IoU: each event's merged box on its central frame against the object's bounding box;
* refined / propagated IoU: the mean over frames of ``|M ∩ G| / |M ∪ G|``, on frames where the
  object is visible (``G`` not empty); a frame the step gave no mask counts 0; propagated IoU is
  split before / after the object starts to move (metadata ``first_moving_frame``, synthetic
  recordings);
* network: the same mean IoU of the thresholded network output, and the false-positive area,
  the mean fraction of the image marked dynamic outside ``G``.

``python -m bench.trainer_eval --work work/dynamic REC ...`` prints the step table.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from edge.calib.rectify import Rectifier
from edge.errors import EdgeError
from edge.sources.replay import open_replay

BoolMap = NDArray[np.bool_]
U8 = NDArray[np.uint8]


def iou(a: BoolMap, b: BoolMap) -> float:
    u = int((a | b).sum())
    return 1.0 if u == 0 else float((a & b).sum()) / u


def ground_truth(rec: Path) -> tuple[list[BoolMap | None], list[U8], int | None]:
    """Rectified GT masks (None where the recording has none), rectified left images and the
    first moving frame (when the metadata says)."""
    src = open_replay(rec)
    try:
        rect = Rectifier(src.calibration, src.rectification)
        masks: list[BoolMap | None] = []
        images: list[U8] = []
        for i in range(len(src)):
            f = rect.rectify(src[i])
            masks.append(None if f.gt_mask is None else np.asarray(f.gt_mask, bool))
            images.append(np.ascontiguousarray(f.left))
        meta = getattr(src, "metadata", {}) or {}
        scene = meta.get("scene", {}) if isinstance(meta, dict) else {}
        first = scene.get("first_moving_frame") if isinstance(scene, dict) else None
        if first is None and isinstance(scene, dict) and scene.get("dynamic") is False:
            first = None
        return masks, images, None if first is None else int(first)
    finally:
        src.close()


def _bbox_mask(shape: tuple[int, int], box: Sequence[int]) -> BoolMap:
    m = np.zeros(shape, bool)
    x0, y0, x1, y1 = (int(v) for v in box)
    m[y0:y1, x0:x1] = True
    return m


def _gt_bbox(g: BoolMap) -> BoolMap:
    ys, xs = np.nonzero(g)
    return _bbox_mask(g.shape, (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1))


def mean_iou(pred: dict[int, BoolMap], gt: list[BoolMap | None], frames: Sequence[int]
             ) -> float | None:
    vals = []
    for i in frames:
        g = gt[i]
        if g is None or not g.any():
            continue
        m = pred.get(i)
        vals.append(0.0 if m is None else iou(m, g))
    return float(np.mean(vals)) if vals else None


def step_metrics(work: Path, name: str, rec: Path) -> dict[str, Any]:
    """The per-step figures of one training recording."""
    from training_offline.masks_io import load_masks

    gt, _, first = ground_truth(rec)
    n = len(gt)
    out: dict[str, Any] = {"frames": n, "first_moving_frame": first}
    with np.load(work / "windows" / name / "windows.npz") as z:
        dyn = np.asarray(z["dynamic"])
    fired = sorted({int(i) for i in dyn[:, 0]})
    hit_frames, miss_windows = set(), 0
    for f, x0, y0, x1, y1 in dyn:
        g = gt[int(f)]
        if g is not None and g[y0:y1, x0:x1].any():
            hit_frames.add(int(f))
        else:
            miss_windows += 1
    out["windows"] = {
        "fired": len(dyn), "frames_fired": len(fired), "frames_hit": len(hit_frames),
        "frames_fired_before_motion": sum(1 for f in fired if first is not None and f < first),
        "windows_off_object": miss_windows,
        "first_hit_frame": min(hit_frames) if hit_frames else None}
    events = json.loads((work / "refine" / name / "events.json").read_text())
    box_ious = []
    for ev in events:
        c = int(ev["central"])
        g = gt[c]
        if g is not None and g.any():
            box_ious.append(iou(_bbox_mask(g.shape, ev["boxes"][str(c)]), _gt_bbox(g)))
    out["box_iou"] = float(np.mean(box_ious)) if box_ious else None
    anchors = load_masks(work / "refine" / name / "anchors.npz")
    out["refined_iou"] = mean_iou(anchors, gt, sorted(anchors))
    out["refined_frames"] = len(anchors)
    prop = load_masks(work / "propagate" / name / "masks.npz")
    split = first if first is not None else n
    out["propagated_iou"] = {"all": mean_iou(prop, gt, range(n)),
                             "before_motion": mean_iou(prop, gt, range(split)),
                             "after_motion": mean_iou(prop, gt, range(split, n))}
    out["propagated_frames"] = len(prop)
    return out


def network_metrics(segment: Callable[[U8], BoolMap], rec: Path, every: int = 1
                    ) -> dict[str, Any]:
    """Mean IoU and false-positive area of a segmenter (full grey image -> bool dynamic mask)
    over every ``every``-th frame with a ground-truth mask."""
    gt, images, _ = ground_truth(rec)
    ious, fps = [], []
    for g, im in zip(gt[::every], images[::every], strict=True):
        if g is None:
            continue
        m = segment(im)
        if g.any():
            ious.append(iou(m, g))
        fps.append(float((m & ~g).mean()))
    return {"iou": float(np.mean(ious)) if ious else None,
            "fp_area": float(np.mean(fps)) if fps else None, "frames": len(images),
            "frames_with_object": len(ious)}


def _f(v: Any, pct: bool = False) -> str:
    if v is None:
        return "—"
    return f"{100 * v:.2f} %" if pct else f"{v:.3f}"


def report(manifest: dict[str, Any]) -> str:
    """Markdown tables of a manifest's measured figures (for BENCHMARKS.md)."""
    m = manifest.get("metrics", {})
    out = ["| training recording | frames fired (hit the object / before it moves) | "
           "box IoU | refined IoU (frames) | propagated IoU all / before / after moving |",
           "|---|---|---|---|---|"]
    for name, s in m.get("steps", {}).items():
        w, p = s["windows"], s["propagated_iou"]
        out.append(f"| {name} | {w['frames_fired']} ({w['frames_hit']} / "
                   f"{w['frames_fired_before_motion']}) | {_f(s['box_iou'])} | "
                   f"{_f(s['refined_iou'])} ({s['refined_frames']}) | {_f(p['all'])} / "
                   f"{_f(p['before_motion'])} / {_f(p['after_motion'])} |")
    out += ["", "| unseen recording | IoU fp32 | IoU int8 | false-positive area fp32 | int8 |",
            "|---|---|---|---|---|"]
    for name, e in m.get("evaluation", {}).items():
        out.append(f"| {name} | {_f(e.get('iou_fp32'))} | {_f(e.get('iou_int8'))} | "
                   f"{_f(e.get('fp_area_fp32'), True)} | {_f(e.get('fp_area_int8'), True)} |")
    lat = manifest.get("latency_ms", {})
    tr = manifest.get("training", {})
    out += ["", f"Latency (one inference, 1 thread, {lat.get('machine')}): fp32 "
            f"{lat.get('fp32')} ms, int8 {lat.get('int8')} ms. Training time: "
            f"{tr.get('seconds')} s; model {manifest.get('model_id')}."]
    return "\n".join(out)


def model_table(manifest_path: Path, recordings: Sequence[Path]) -> str:
    """IoU and false-positive area of a shipped model's fp32 and int8 files, measured through the
    runtime's own provider (:class:`edge.mask.model.OnnxMask`: its resize, normalisation,
    upsampling and threshold)."""
    from edge.mask.manifest import load_manifest
    from edge.mask.model import OnnxMask
    from edge.types import StereoFrame

    man = load_manifest(manifest_path)
    providers = {kind: OnnxMask(man, precision=kind) for kind in man.files}
    rows = ["| recording | size | IoU fp32 | IoU int8 | false-positive area fp32 | int8 |",
            "|---|---|---|---|---|---|"]
    for rec in recordings:
        res = {}
        for kind, prov in providers.items():
            def segment(im: U8, pv: OnnxMask = prov) -> BoolMap:
                return np.asarray(pv.mask_for(StereoFrame(index=0, t_ns=0, left=im, right=im)),
                                  bool)
            res[kind] = network_metrics(segment, rec)
        _, images, _ = ground_truth(rec)
        size = f"{images[0].shape[1]}x{images[0].shape[0]}"
        f32, i8 = res.get("fp32", {}), res.get("int8", {})
        rows.append(f"| {rec} | {size} | {_f(f32.get('iou'))} | {_f(i8.get('iou'))} | "
                    f"{_f(f32.get('fp_area'), True)} | {_f(i8.get('fp_area'), True)} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except (EdgeError, OSError) as exc:  # a bad recording or manifest: one line, no traceback
        print(f"trainer_eval: error: {exc}", file=sys.stderr)
        return 2


def _main(argv: list[str] | None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.trainer_eval",
                                 description="The trainer's per-step figures against GT.")
    ap.add_argument("--work", type=Path)
    ap.add_argument("--manifest", type=Path, help="print the manifest's figures as markdown")
    ap.add_argument("--model", type=Path,
                    help="a manifest (models/NAME.json): measure its fp32 and int8 networks on "
                         "the recordings (IoU, false-positive area) and print a markdown table")
    ap.add_argument("recordings", nargs="*", type=Path)
    args = ap.parse_args(argv)
    if args.model is not None:
        print(model_table(args.model, args.recordings))
        return 0
    if args.manifest is not None:
        print(report(json.loads(args.manifest.read_text())))
        return 0
    if args.work is None:
        ap.error("--work is needed with recordings")
    from training_offline.pipeline import unique_names

    for rec, name in zip(args.recordings, unique_names(args.recordings), strict=True):
        print(name, json.dumps(step_metrics(args.work, name, rec)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
