"""A tiny mask network with a known answer, written as an ``edge.mask-model/1`` model folder.

The graph follows docs/mask_model.md: input ``image`` float32 ``(1, 1, H, W)``, a 1x1
convolution to two logits ``(-g x, +g x)``, a softmax over the two classes, and the dynamic
class sliced out as ``prob_dynamic`` ``(1, 1, H, W)``. So ``prob = sigmoid(2 g x)`` with
``x = (pixel / 255 - mean) / std``: a pixel is dynamic exactly where ``pixel / 255 > mean``
(threshold 0.5). The int8 file is the same graph statically quantised (QDQ) by ONNX Runtime.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper


def tiny_graph(h: int, w: int, gain: float = 10.0, input_name: str = "image") -> onnx.ModelProto:
    """The known-answer network at input size ``h x w``."""
    weight = numpy_helper.from_array(np.array([-gain, gain], np.float32).reshape(2, 1, 1, 1), "w")
    bias = numpy_helper.from_array(np.zeros(2, np.float32), "b")
    starts = numpy_helper.from_array(np.array([1], np.int64), "starts")
    ends = numpy_helper.from_array(np.array([2], np.int64), "ends")
    axes = numpy_helper.from_array(np.array([1], np.int64), "axes")
    nodes = [
        helper.make_node("Conv", [input_name, "w", "b"], ["logits"], kernel_shape=[1, 1]),
        helper.make_node("Softmax", ["logits"], ["probs"], axis=1),
        helper.make_node("Slice", ["probs", "starts", "ends", "axes"], ["prob_dynamic"]),
    ]
    graph = helper.make_graph(
        nodes, "tiny_mask",
        [helper.make_tensor_value_info(input_name, TensorProto.FLOAT, [1, 1, h, w])],
        [helper.make_tensor_value_info("prob_dynamic", TensorProto.FLOAT, [1, 1, h, w])],
        initializer=[weight, bias, starts, ends, axes],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def _quantise(fp32: Path, int8: Path, h: int, w: int) -> None:
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quantize_static,
    )

    class Reader(CalibrationDataReader):  # type: ignore[misc]
        def __init__(self) -> None:
            rng = np.random.default_rng(1)
            self._data = iter([{"image": rng.uniform(-2, 2, (1, 1, h, w)).astype(np.float32)}
                               for _ in range(4)])

        def get_next(self) -> dict[str, np.ndarray] | None:
            return next(self._data, None)

    quantize_static(str(fp32), str(int8), Reader(), quant_format=QuantFormat.QDQ,
                    activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8)


def _entry(path: Path) -> dict[str, object]:
    data = path.read_bytes()
    return {"path": path.name, "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}


def write_tiny_model(folder: Path, name: str = "tiny", h: int = 24, w: int = 32, *,
                     int8: bool = True, mean: float = 0.5, std: float = 0.25,
                     threshold: float = 0.5) -> Path:
    """Write ``NAME.onnx`` (+ ``NAME.int8.onnx``) and ``NAME.json`` into ``folder``; returns the
    manifest's path."""
    folder.mkdir(parents=True, exist_ok=True)
    fp32 = folder / f"{name}.onnx"
    onnx.save(tiny_graph(h, w), str(fp32))
    files = {"fp32": _entry(fp32)}
    if int8:
        q = folder / f"{name}.int8.onnx"
        _quantise(fp32, q, h, w)
        files["int8"] = _entry(q)
    sha = str(files["fp32"]["sha256"])
    manifest = {
        "format": "edge.mask-model/1",
        "model_id": f"{name}-{sha[:8]}",
        "project_version": "0.1.0",
        "files": files,
        "input": {"name": "image", "height": h, "width": w, "channels": 1, "layout": "NCHW",
                  "dtype": "float32"},
        "output": {"name": "prob_dynamic", "classes": ["static", "dynamic"]},
        "normalisation": {"mean": mean, "std": std},
        "threshold": threshold,
        "training": {"recordings": [], "command": "tests", "architecture": "1x1 conv",
                     "seconds": 0.0},
        "metrics": {},
        "latency_ms": {"fp32": 0.0, "int8": 0.0, "machine": "tests"},
    }
    path = folder / f"{name}.json"
    path.write_text(json.dumps(manifest, indent=2), encoding="utf-8")
    return path
