"""Give a model the sigmoid head: the same probability, a third less inference time.

    python -m training_offline.rehead models/dynamic.json [--evaluate REC ...]

The trainer used to export ``prob_dynamic = softmax(logits, axis=1)[:, 1]``. For two classes
that is ``sigmoid(logit_dynamic - logit_static)`` exactly, and ONNX Runtime's channel softmax over
a ``(1, 2, 192, 320)`` tensor took 2.4 of the network's 7.4 ms on the 2-core AMD EPYC (its
profiler, one thread): a third of the inference, more than any convolution. The trainer now
exports the sigmoid head itself (:class:`training_offline.model.ProbDynamic`); this tool rewrites a
model exported before that, without retraining:

1. in the fp32 graph, the ``Softmax(axis=1) -> Slice[1:2]`` tail becomes ``Slice[1:2] -
   Slice[0:1] -> Sigmoid`` (checked: outputs equal the old graph's within 1e-5 on the training
   recordings' frames and on noise);
2. the manifest's fp32 sha256, size and model id follow the new file;
3. the int8 network is quantised again from it and both are timed and, with ``--evaluate``,
   measured again (:func:`training_offline.requantise.requantise`).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import onnx
from onnx import helper, numpy_helper

from edge.errors import EdgeError
from training_offline.export import onnx_infer, session
from training_offline.frames import LeftImages
from training_offline.requantise import params_of, requantise, run_manifest_tool
from training_offline.workdir import file_sha256, write_json

#: Largest difference allowed between the old and the new head's probabilities.
MAX_DIFF = 1e-5


def sigmoid_head(model: onnx.ModelProto) -> onnx.ModelProto:
    """``model`` with its ``Softmax(axis=1) -> Slice(channel 1)`` output tail replaced by
    ``Sigmoid(channel 1 - channel 0)``; raises :class:`EdgeError` when the tail is not that."""
    g = model.graph
    out = g.output[0].name
    producer = {o: n for n in g.node for o in n.output}
    tail = producer.get(out)
    soft = producer.get(tail.input[0]) if tail is not None and tail.input else None
    if tail is None or tail.op_type != "Slice" or soft is None or soft.op_type != "Softmax":
        raise EdgeError(f"the graph's output {out!r} is not Slice(Softmax(...)): nothing to do")
    axis = next((helper.get_attribute_value(a) for a in soft.attribute if a.name == "axis"), -1)
    if axis != 1:
        raise EdgeError(f"the softmax is over axis {axis}, not the class axis 1")
    logits = soft.input[0]
    consts = {n.output[0]: numpy_helper.to_array(n.attribute[0].t)
              for n in g.node if n.op_type == "Constant" and n.output[0] in tail.input[1:]}
    starts, ends = consts.get(tail.input[1]), consts.get(tail.input[2])
    if starts is None or ends is None or list(starts) != [1] or list(ends) != [2]:
        raise EdgeError("the output slice is not channel 1 of the softmax")

    def const(name: str, value: int) -> onnx.NodeProto:
        return helper.make_node("Constant", [], [name],
                                value=numpy_helper.from_array(np.array([value], np.int64), name))

    new = [const("head_c0", 0), const("head_c1", 1), const("head_c2", 2),
           helper.make_node("Slice", [logits, "head_c0", "head_c1", "head_c1"],
                            ["logit_static"]),
           helper.make_node("Slice", [logits, "head_c1", "head_c2", "head_c1"],
                            ["logit_dynamic"]),
           helper.make_node("Sub", ["logit_dynamic", "logit_static"], ["logit_margin"]),
           helper.make_node("Sigmoid", ["logit_margin"], [out])]
    drop = {id(soft), id(tail)}
    used = {i for n in g.node if id(n) not in drop for i in n.input}
    keep = [n for n in g.node if id(n) not in drop
            and not (n.op_type == "Constant" and n.output[0] in tail.input[1:]
                     and n.output[0] not in used)]
    del g.node[:]
    g.node.extend(keep + new)
    onnx.checker.check_model(model)
    return model


def rehead(manifest_path: Path, evaluate: list[Path]) -> dict[str, Any]:
    """Rewrite the fp32 network of ``manifest_path`` (see the module); the new manifest."""
    man = json.loads(manifest_path.read_text())
    folder = manifest_path.parent
    fp32 = folder / man["files"]["fp32"]["path"]
    if file_sha256(fp32) != man["files"]["fp32"]["sha256"]:
        raise EdgeError(f"{fp32}: its sha256 is not the manifest's; not touching this model")
    part = fp32.with_name(fp32.name + ".new")
    onnx.save(sigmoid_head(onnx.load(str(fp32))), str(part))
    p = params_of(man)
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (p.input_h, p.input_w), dtype=np.uint8)]
    for r in man["training"]["recordings"]:
        rec = Path(r["path"])
        if rec.exists():
            v = LeftImages(rec)
            try:
                frames += [v[i] for i in range(0, len(v), max(1, len(v) // 8))]
            finally:
                v.close()
    old, new = session(fp32), session(part)
    diff = max(float(np.abs(onnx_infer(old, [f], p)[0] - onnx_infer(new, [f], p)[0]).max())
               for f in frames)
    if diff > MAX_DIFF:
        part.unlink()
        raise EdgeError(f"{part}: the new head differs from the old by {diff:.2e} (> {MAX_DIFF})")
    sha = file_sha256(part)
    os.replace(part, fp32)
    name = str(man["model_id"]).rsplit("-", 1)[0]
    man["files"]["fp32"] = {"path": fp32.name, "sha256": sha, "bytes": fp32.stat().st_size}
    man["model_id"] = f"{name}-{sha[:8]}"
    man.setdefault("metrics", {})["sigmoid_head"] = (
        f"softmax head rewritten as sigmoid(logit difference) by training_offline.rehead; "
        f"largest probability difference {diff:.1e} on {len(frames)} frames")
    write_json(manifest_path, man)
    return requantise(manifest_path, evaluate)


def main(argv: list[str] | None = None) -> int:
    man = run_manifest_tool("rehead", __doc__ or "", rehead, argv)
    if man is None:
        return 2
    print(f"{man['model_id']}: latency fp32 {man['latency_ms']['fp32']} ms, "
          f"int8 {man['latency_ms']['int8']} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
