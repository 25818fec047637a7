"""Step 6-7: export the trained network, check it, measure it, write the manifest.

Order: fp32 ONNX, checked against PyTorch on training frames; int8 (calibrated on training
frames); latency of both on this machine; then — measurement only, the model is final by now —
the figures against ground truth where recordings carry it (bench.trainer_eval); last the
manifest, by rename. The manifest's ``metrics`` say which figures exist.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from training_offline.export import (
    calibration_tensors,
    export_fp32,
    export_int8,
    latency_ms,
    machine,
    manifest,
    onnx_infer,
    session,
)
from training_offline.model import DeepLabLite
from training_offline.pipeline import RecordingResult, TrainerConfig, all_frames
from training_offline.train import infer
from training_offline.workdir import write_json

log = logging.getLogger(__name__)


def _parity(net: DeepLabLite, fp32: Path, images: list[np.ndarray], p: Any,
            levels: int) -> float:
    """Largest absolute difference of the dynamic probability, ONNX fp32 vs PyTorch."""
    a = infer(net, images, p, levels=levels)
    b = onnx_infer(session(fp32), images, p)
    return float(max(np.abs(x - y).max() for x, y in zip(a, b, strict=True)))


def evaluate(cfg: TrainerConfig, models: dict[str, Path], results: list[RecordingResult],
             evaluate_recs: list[Path], work: Path) -> dict[str, Any]:
    """Figures against ground truth (only for recordings that carry masks)."""
    try:
        from bench import trainer_eval
    except ImportError:  # bench is part of this distribution; keep the export usable anyway
        return {}
    out: dict[str, Any] = {}
    steps = {}
    for r in results:
        try:
            steps[r.name] = trainer_eval.step_metrics(work, r.name, r.path)
        except (KeyError, ValueError, OSError) as e:
            log.debug("no step metrics for %s: %s", r.name, e)
    steps = {k: v for k, v in steps.items() if v.get("propagated_iou", {}).get("all") is not None}
    if steps:
        out["steps"] = steps
    sessions = {k: session(v) for k, v in models.items()}

    p = train_params_of(cfg)

    def segmenter(kind: str) -> Any:
        sess = sessions[kind]
        return lambda im: onnx_infer(sess, [im], p)[0] > cfg.threshold

    ev: dict[str, Any] = {}
    for rec in evaluate_recs:
        row: dict[str, Any] = {}
        for kind in sessions:
            m = trainer_eval.network_metrics(segmenter(kind), rec)
            if m["iou"] is None and m["fp_area"] is None:
                continue
            row[f"iou_{kind}"] = m["iou"]
            row[f"fp_area_{kind}"] = m["fp_area"]
        if row:
            ev[str(rec)] = row
    if ev:
        out["evaluation"] = ev
    return out


def train_params_of(cfg: TrainerConfig) -> Any:
    from training_offline.fit import final_params

    return final_params(cfg)


def publish_model(net: DeepLabLite, cfg: TrainerConfig, name: str, out: Path,
                  results: list[RecordingResult], info: dict[str, Any],
                  evaluate_recs: list[Path], work: Path, argv: list[str],
                  seconds: dict[str, float]) -> dict[str, Any]:
    p = train_params_of(cfg)
    fp32 = out
    export_fp32(net, p, fp32, cfg.pyramid_levels)
    frames = [im for r in results for im in all_frames(r)]
    sample = frames[:: max(1, len(frames) // 16)][:16]
    parity = _parity(net, fp32, sample, p, cfg.pyramid_levels)
    if parity > 1e-3:
        from edge.errors import EdgeError

        raise EdgeError(f"{fp32}: the ONNX export differs from the PyTorch network by {parity:.2e}"
                        " (probability); not publishing it")
    int8: Path | None = None
    models = {"fp32": fp32}
    if cfg.int8:
        int8 = out.with_name(out.stem + ".int8.onnx")
        export_int8(fp32, int8, calibration_tensors(frames, p))
        models["int8"] = int8
    lat = {k: round(latency_ms(v, p), 3) for k, v in models.items()}
    lat_info: dict[str, Any] = {**lat, "threads": 1, "machine": machine()}
    metrics: dict[str, Any] = {"onnx_vs_torch_max_abs_diff": parity}
    metrics.update(evaluate(cfg, models, results, evaluate_recs, work))
    training = {
        "recordings": [{"path": str(r.path), "fingerprint_sha256": r.fingerprint,
                        "frames_sha256": _frames_sha(r.path), **r.summary}
                       for r in results],
        "command": " ".join(["edge-train", *argv[1:]]) if argv else "edge-train",
        "architecture": f"DeepLabLite(width={cfg.width}) {cfg.input_w}x{cfg.input_h} grey, "
                        f"{cfg.pyramid_levels} pyramid level(s), max",
        "procedure": cfg.procedure, "seconds": {k: round(v, 1) for k, v in seconds.items()},
        "config": cfg.as_dict(), **{k: v for k, v in info.items() if k != "train_params"},
    }
    man = manifest(name, fp32, int8, p, cfg.threshold, training, metrics, lat_info,
                   cfg.pyramid_levels)
    write_json(out.with_suffix(".json"), man)
    return man


def _frames_sha(rec: Path) -> str | None:
    from training_offline.workdir import file_sha256

    f = rec / "frames.bin"
    return file_sha256(f) if f.is_file() else None
