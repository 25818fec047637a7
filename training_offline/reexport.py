"""Export a model's network again, from its weights, in the trainer's current graph.

    python -m training_offline.reexport models/dynamic.json \
        --weights WORK/train/superimpose/final.pt [--evaluate REC ...]

For a model exported by an older trainer whose graph differs only in what surrounds the network
(here: the output upsampled to the input inside the graph, where the trainer now gives it at the
decoder's stride 4, ``output.stride``; docs/mask_model.md). The weights are the final net the
trainer saved in its work folder. Only the same network is re-exported:

1. the weights, run the way the manifest's graph runs them (its pyramid levels and output
   stride), must give the manifest's fp32 probabilities within :data:`SAME_NET` on noise and on
   frames of the training recordings; other weights are refused;
2. the new fp32 graph (:func:`training_offline.export.export_fp32`) must match the weights within
   the trainer's own parity bound;
3. the manifest's fp32 entry, model id, ``output.stride`` and parity follow the new file, and the
   int8 network is quantised again from it, both timed and, with ``--evaluate``, measured again
   (:func:`training_offline.requantise.requantise`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from edge.errors import EdgeError
from training_offline.export import export_fp32, onnx_infer, session
from training_offline.frames import LeftImages
from training_offline.model import OUTPUT_STRIDE, DeepLabLite
from training_offline.requantise import params_of, requantise
from training_offline.train import infer
from training_offline.workdir import file_sha256, write_json

#: Largest probability difference between the weights and the manifest's graph.
SAME_NET = 1e-4
#: Largest probability difference between the new graph and the weights (the trainer's bound).
PARITY = 1e-3


def _frames(man: dict[str, Any], h: int, w: int) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (h, w), dtype=np.uint8)]
    for r in man["training"]["recordings"]:
        rec = Path(r["path"])
        if rec.exists():
            v = LeftImages(rec)
            try:
                frames += [v[i] for i in range(0, len(v), max(1, len(v) // 8))]
            finally:
                v.close()
    return frames


def reexport(manifest_path: Path, weights: Path, evaluate: list[Path]) -> dict[str, Any]:
    """Re-export the network of ``manifest_path`` from ``weights`` (see the module); the new
    manifest."""
    man = json.loads(manifest_path.read_text())
    fp32 = manifest_path.parent / man["files"]["fp32"]["path"]
    if file_sha256(fp32) != man["files"]["fp32"]["sha256"]:
        raise EdgeError(f"{fp32}: its sha256 is not the manifest's; not touching this model")
    p = params_of(man)
    levels = int(man["output"].get("pyramid_levels", 1))
    old_stride = int(man["output"].get("stride", 1))
    width = int(man.get("training", {}).get("config", {}).get("width", 16))
    net = DeepLabLite(width)
    try:
        net.load_state_dict(torch.load(weights, map_location="cpu", weights_only=True))
    except (RuntimeError, KeyError) as e:
        raise EdgeError(f"{weights}: not the weights of a DeepLabLite(width={width}): "
                        f"{str(e).splitlines()[0]}") from None
    net.eval()
    frames = _frames(man, p.input_h, p.input_w)

    def diff(graph: Path, stride: int) -> float:
        a = infer(net, frames, p, levels=levels, stride=stride)
        b = onnx_infer(session(graph), frames, p)
        return float(max(np.abs(x - y).max() for x, y in zip(a, b, strict=True)))

    same = diff(fp32, old_stride)
    if same > SAME_NET:
        raise EdgeError(f"{weights}: these weights give probabilities {same:.1e} away from "
                        f"{fp32}'s (> {SAME_NET}): not its network")
    part = fp32.with_name(fp32.name + ".new")
    export_fp32(net, p, part, levels, OUTPUT_STRIDE)
    parity = diff(part, OUTPUT_STRIDE)
    if parity > PARITY:
        part.unlink()
        raise EdgeError(f"{part}: the export differs from the weights by {parity:.1e}")
    sha = file_sha256(part)
    os.replace(part, fp32)
    name = str(man["model_id"]).rsplit("-", 1)[0]
    old_id = man["model_id"]
    man["files"]["fp32"] = {"path": fp32.name, "sha256": sha, "bytes": fp32.stat().st_size}
    man["model_id"] = f"{name}-{sha[:8]}"
    man["output"]["stride"] = OUTPUT_STRIDE
    metrics = man.setdefault("metrics", {})
    metrics["onnx_vs_torch_max_abs_diff"] = parity
    metrics["reexport"] = (
        f"{old_id}'s network exported again from {weights.name} by training_offline.reexport "
        f"(output at stride {OUTPUT_STRIDE}); the weights matched the old graph within "
        f"{same:.1e} on {len(frames)} frames")
    write_json(manifest_path, man)
    return requantise(manifest_path, evaluate)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m training_offline.reexport",
                                 description=(__doc__ or "").split("\n\n", maxsplit=1)[0])
    ap.add_argument("manifest", type=Path)
    ap.add_argument("--weights", type=Path, required=True,
                    help="the final net's weights from the trainer's work folder (final.pt)")
    ap.add_argument("--evaluate", nargs="*", type=Path, default=[], metavar="REC",
                    help="recordings with ground-truth masks to measure fp32 and int8 on")
    args = ap.parse_args(argv)
    try:
        man = reexport(args.manifest, args.weights, args.evaluate)
    except (EdgeError, OSError, KeyError, ValueError) as e:
        print(f"reexport: error: {e}", file=sys.stderr)
        return 2
    print(f"{man['model_id']}: output stride {man['output']['stride']}; latency fp32 "
          f"{man['latency_ms']['fp32']} ms, int8 {man['latency_ms']['int8']} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
