"""Make a model's int8 network again from its fp32 one, and update the manifest.

    python -m training_offline.requantise models/dynamic.json [--evaluate REC ...]

For a model quantised by an older trainer: the int8 network is calibrated again on the frames of
the training recordings the manifest lists (static QDQ,
:func:`training_offline.export.export_int8`), its sha256, size and the latency of both files on
this machine go into the manifest, and the recordings given to ``--evaluate`` are measured again
(fp32 and int8). Evaluation figures of the
old int8 file that were not measured again are removed: they described another file. The fp32
network, and so the model id, do not change.

Why it exists: the first shipped int8 network was quantised without ``reduce_range``; on a CPU
with AVX2 and no VNNI (the AMD EPYC seen here) its 8-bit activations saturate and its IoU fell by
up to 0.15 against fp32, while on an AVX-512 VNNI Xeon it matched fp32 within 0.013.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from edge.errors import EdgeError
from training_offline.export import (
    calibration_tensors,
    export_int8,
    latency_ms,
    machine,
    onnx_infer,
    session,
)
from training_offline.frames import LeftImages
from training_offline.train import TrainParams
from training_offline.workdir import file_sha256, write_json


class _Frames(Sequence[NDArray[np.uint8]]):
    """The frames of several recordings, end to end, read when asked for."""

    def __init__(self, views: list[LeftImages]) -> None:
        self._views = views
        self._ends = np.cumsum([len(v) for v in views])

    def __len__(self) -> int:
        return int(self._ends[-1]) if len(self._ends) else 0

    def __getitem__(self, i: int) -> NDArray[np.uint8]:  # type: ignore[override]
        k = int(np.searchsorted(self._ends, i, side="right"))
        start = int(self._ends[k - 1]) if k else 0
        return self._views[k][i - start]


def params_of(man: dict[str, Any]) -> TrainParams:
    """The input size and normalisation a manifest records, as the trainer's parameters."""
    return TrainParams(input_w=int(man["input"]["width"]), input_h=int(man["input"]["height"]),
                       mean=float(man["normalisation"]["mean"]),
                       std=float(man["normalisation"]["std"]))


def requantise(manifest_path: Path, evaluate: list[Path]) -> dict[str, Any]:
    """Re-quantise the int8 network of ``manifest_path`` (see the module); returns the new
    manifest."""
    man = json.loads(manifest_path.read_text())
    folder = manifest_path.parent
    fp32 = folder / man["files"]["fp32"]["path"]
    if file_sha256(fp32) != man["files"]["fp32"]["sha256"]:
        raise EdgeError(f"{fp32}: its sha256 is not the manifest's; not touching this model")
    recs = [Path(r["path"]) for r in man["training"]["recordings"]]
    missing = [r for r in recs if not r.exists()]
    if missing:
        raise EdgeError(f"{missing[0]}: a training recording of {manifest_path} is not here "
                        "(run from the folder the trainer ran in); its frames calibrate int8")
    p = params_of(man)
    int8_name = man["files"].get("int8", {}).get("path") or fp32.stem + ".int8.onnx"
    int8 = folder / int8_name
    part = int8.with_name(int8.name + ".new")
    views = [LeftImages(r) for r in recs]
    try:
        # the trainer's calibration frames, read one by one (not every frame of every recording)
        export_int8(fp32, part, calibration_tensors(_Frames(views), p))
    finally:
        for v in views:
            v.close()
    man["files"]["int8"] = {"path": int8_name, "sha256": file_sha256(part),
                            "bytes": part.stat().st_size}
    man["latency_ms"] = {"fp32": round(latency_ms(fp32, p), 3),
                         "int8": round(latency_ms(part, p), 3), "threads": 1,
                         "machine": machine()}
    ev = man.setdefault("metrics", {}).setdefault("evaluation", {})
    for row in ev.values():
        for k in ("iou_int8", "fp_area_int8"):
            row.pop(k, None)
    if evaluate:
        from bench import trainer_eval

        sessions = {"fp32": session(fp32), "int8": session(part)}
        thr = float(man["threshold"])
        for rec in evaluate:
            row = ev.setdefault(str(rec), {})  # the trainer's --evaluate keys: the path as given
            for kind, sess in sessions.items():
                def segment(im: NDArray[np.uint8], s: Any = sess) -> NDArray[np.bool_]:
                    return np.asarray(onnx_infer(s, [im], p)[0] > thr, bool)

                m = trainer_eval.network_metrics(segment, rec)
                row[f"iou_{kind}"] = m["iou"]
                row[f"fp_area_{kind}"] = m["fp_area"]
    man["metrics"]["int8_quantisation"] = (
        "static QDQ, U8S8, per-channel, reduce_range (7-bit weights), the image-pooling branch "
        "in float, calibrated on 32 training frames; re-quantised by training_offline.requantise")
    os.replace(part, int8)
    write_json(manifest_path, man)
    return man


def run_manifest_tool(name: str, doc: str, tool: Callable[[Path, list[Path]], dict[str, Any]],
                      argv: list[str] | None) -> dict[str, Any] | None:
    """``python -m training_offline.NAME MANIFEST [--evaluate REC ...]``: the new manifest, or
    None after one ``NAME: error: ...`` line."""
    ap = argparse.ArgumentParser(prog=f"python -m training_offline.{name}",
                                 description=doc.split("\n\n", maxsplit=1)[0])
    ap.add_argument("manifest", type=Path)
    ap.add_argument("--evaluate", nargs="*", type=Path, default=[], metavar="REC",
                    help="recordings with ground-truth masks to measure fp32 and int8 on")
    args = ap.parse_args(argv)
    try:
        return tool(args.manifest, args.evaluate)
    except (EdgeError, OSError, KeyError, ValueError) as e:
        print(f"{name}: error: {e}", file=sys.stderr)
        return None


def main(argv: list[str] | None = None) -> int:
    man = run_manifest_tool("requantise", __doc__ or "", requantise, argv)
    if man is None:
        return 2
    print(f"{man['model_id']}: int8 {man['files']['int8']['sha256'][:12]} "
          f"({man['files']['int8']['bytes'] / 1e6:.2f} MB); latency fp32 "
          f"{man['latency_ms']['fp32']} ms, int8 {man['latency_ms']['int8']} ms")
    for name, row in man["metrics"].get("evaluation", {}).items():
        if "iou_int8" in row:
            f = row.get("iou_fp32")
            q = row.get("iou_int8")
            print(f"  {name}: IoU fp32 {f if f is None else round(f, 3)}, int8 "
                  f"{q if q is None else round(q, 3)}; false-positive area fp32 "
                  f"{100 * row['fp_area_fp32']:.2f} %, int8 {100 * row['fp_area_int8']:.2f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
