"""Step 6, export: ONNX fp32, int8 (static, calibrated on training frames) and the manifest.

The graph follows docs/mask_model.md: ``image (1,1,H,W)`` float32 normalised grey ->
``prob_dynamic (1,1,H,W)``. int8 is onnxruntime's static quantisation in the QDQ format
(U8S8: uint8 activations, int8 per-channel weights with ``reduce_range``; ``quant_pre_process``
first; the ASPP's image-pooling branch left in float), calibrated on frames the network was
trained on. Both files are written next to each
other, then the manifest — each by rename, so an interrupted export leaves either the old model
or the new one, never half of one.
"""

from __future__ import annotations

import contextlib
import logging
import os
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import torch
from numpy.typing import NDArray

from training_offline.dataset import normalise, resize_input
from training_offline.model import DeepLabLite, ProbDynamic
from training_offline.train import TrainParams

log = logging.getLogger(__name__)

U8 = NDArray[np.uint8]


def export_fp32(net: DeepLabLite, p: TrainParams, out: Path, levels: int = 1) -> None:
    """Write the fp32 ONNX graph, the network over ``levels`` pyramid levels, to ``out``
    (atomically)."""
    model = ProbDynamic(net.eval().cpu(), levels)
    x = torch.zeros(1, 1, p.input_h, p.input_w)
    tmp = out.with_name(out.name + ".part")
    torch.onnx.export(model, (x,), str(tmp), input_names=["image"],
                      output_names=["prob_dynamic"], opset_version=17, dynamo=False)
    os.replace(tmp, out)


class _Calibration:
    """onnxruntime's CalibrationDataReader protocol over a list of input tensors."""

    def __init__(self, tensors: list[NDArray[np.float32]]) -> None:
        self._it = iter(tensors)

    def get_next(self) -> dict[str, NDArray[np.float32]] | None:
        x = next(self._it, None)
        return None if x is None else {"image": x}


def calibration_tensors(images: Sequence[U8], p: TrainParams, n: int = 32
                        ) -> list[NDArray[np.float32]]:
    """``n`` training frames spread over the recordings, as network inputs."""
    if not images:
        return []
    idx = np.linspace(0, len(images) - 1, min(n, len(images))).round().astype(int)
    return [normalise(resize_input(images[i], p.input_w, p.input_h)[None], p.mean, p.std)
            for i in idx]


def image_pooling_nodes(graph: Any) -> list[str]:
    """The nodes of every image-pooling branch of an ONNX graph: each GlobalAveragePool and the
    chain of single-consumer nodes after it (the 1x1 convolution and its activation), up to the
    node that spreads the pooled vector over the image (Expand, Resize, Tile) or joins it to the
    other branches (Concat)."""
    consumers: dict[str, list[Any]] = {}
    for node in graph.node:
        for name in node.input:
            consumers.setdefault(name, []).append(node)
    found: list[str] = []
    for node in graph.node:
        if node.op_type != "GlobalAveragePool":
            continue
        while True:
            found.append(node.name)
            after = [c for o in node.output for c in consumers.get(o, [])]
            if len(after) != 1 or after[0].op_type in ("Expand", "Resize", "Tile", "Concat"):
                break
            node = after[0]
    return found


def logit_head_nodes(graph: Any) -> list[str]:
    """The nodes between the last convolutions and the graph's outputs, those convolutions
    included: walking back from each output through the node producing each input, stopping at
    (and keeping) a Conv. Here: each pyramid level's 1x1 classifier, the upsampling of its two
    logits, their difference, the sigmoid and the pyramid's maximum."""
    producer = {o: n for n in graph.node for o in n.output}
    found: list[str] = []
    todo = [producer[o.name] for o in graph.output if o.name in producer]
    while todo:
        node = todo.pop()
        if node.name in found:
            continue
        found.append(node.name)
        if node.op_type == "Conv":
            continue
        todo.extend(producer[i] for i in node.input if i in producer)
    return found


def export_int8(fp32: Path, out: Path, calib: list[NDArray[np.float32]]) -> None:
    """Statically quantise ``fp32`` into ``out`` (QDQ, U8S8, per-channel, ``reduce_range``),
    the image-pooling branches (:func:`image_pooling_nodes`) and the logit head
    (:func:`logit_head_nodes`) left in float.

    uint8 activations, not the quantiser's default int8: ONNX Runtime's x86 convolutions take
    uint8 activations with int8 weights, and with int8 activations about a third of this
    network's convolutions stayed in float, with a quantise/dequantise pair around each. On the
    AVX2 EPYC here U8S8 ran at 0.73x fp32's time and S8S8 at 1.14x, with the same masks
    (BENCHMARKS.md, 2026-12-21, fifth sitting). ``reduce_range`` (7-bit weights) keeps the
    products from saturating on CPUs without VNNI (REFERENCE.md section 7).

    The image-pooling branch stays in float: its one pooled vector is added to every pixel's
    logit, so its quantisation error moves the whole mask's edge. It was the tensor with the
    lowest signal-to-quantisation-noise ratio (12.5 dB, the others 20-45 dB) on zoomed training
    frames, and left in float it brought int8 from up to 0.020 to within 0.006 IoU of fp32 on
    the unseen recordings, at no measurable cost (a 1x1 convolution on a 1x1 map; BENCHMARKS.md,
    2026-12-21, sixth sitting).

    The logit head stays in float too: the mask is where the two logits' difference crosses 0,
    and their 8-bit steps, taken over the whole range MinMax calibration saw, moved that edge.
    On a rebuild (2026-12-25) quantising it cost 0.13 IoU on one unseen recording (hard_dromedary
    0.574 against fp32 0.700); in float every unseen recording was within 0.007 of fp32. It
    costs the upsampling of two channels to the input's size in float: 3.6 -> 4.0 ms per image
    on the AVX2 EPYC (fp32: 4.5 ms; BENCHMARKS.md, 2026-12-25)."""
    import onnx
    from onnxruntime.quantization import QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    with tempfile.TemporaryDirectory() as td:
        pre = Path(td) / "pre.onnx"
        quant_pre_process(str(fp32), str(pre), skip_symbolic_shape=True)
        graph = onnx.load(str(pre)).graph
        keep_float = image_pooling_nodes(graph) + logit_head_nodes(graph)
        tmp = out.with_name(out.name + ".part")
        with _quiet_root_logger():  # the quantiser logs each shared bias it copies, at INFO
            quantize_static(str(pre), str(tmp), _Calibration(calib),
                            quant_format=QuantFormat.QDQ, per_channel=True, reduce_range=True,
                            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                            nodes_to_exclude=keep_float)
        os.replace(tmp, out)


@contextlib.contextmanager
def _quiet_root_logger() -> Iterator[None]:
    """onnxruntime.quantization logs through the root logger (``logging.info``); the pyramid's
    levels share their weights, and it announces every copy it makes of them."""
    root = logging.getLogger()
    level = root.level
    root.setLevel(max(level, logging.WARNING))
    try:
        yield
    finally:
        root.setLevel(level)


def session(path: Path, threads: int = 1) -> ort.InferenceSession:
    """An ONNX Runtime session with the runtime's own settings (edge.mask.model)."""
    from edge.mask.model import session_options

    return ort.InferenceSession(str(path), session_options(threads),
                                providers=["CPUExecutionProvider"])


def onnx_infer(sess: ort.InferenceSession, images: Sequence[U8], p: TrainParams
               ) -> list[NDArray[np.float32]]:
    """Dynamic probability of each full-size image through an ONNX session."""
    import cv2

    out = []
    for im in images:
        x = normalise(resize_input(im, p.input_w, p.input_h)[None], p.mean, p.std)
        prob = sess.run(["prob_dynamic"], {"image": x})[0][0, 0]
        out.append(np.asarray(cv2.resize(prob, (im.shape[1], im.shape[0]),
                                          interpolation=cv2.INTER_LINEAR), np.float32))
    return out


def latency_ms(path: Path, p: TrainParams, runs: int = 30, threads: int = 1) -> float:
    """Median latency (ms) of one inference on this machine."""
    sess = session(path, threads)
    x = np.zeros((1, 1, p.input_h, p.input_w), np.float32)
    for _ in range(3):
        sess.run(None, {"image": x})
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        sess.run(None, {"image": x})
        times.append((time.perf_counter() - t) * 1e3)
    return float(np.median(times))


def machine() -> str:
    """The CPU model, for latency figures."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def manifest(name: str, fp32: Path, int8: Path | None, p: TrainParams, threshold: float,
             training: dict[str, Any], metrics: dict[str, Any], latency: dict[str, Any],
             levels: int = 1) -> dict[str, Any]:
    """The manifest of docs/mask_model.md."""
    from edge import __version__
    from training_offline.workdir import file_sha256

    files: dict[str, Any] = {"fp32": {"path": fp32.name, "sha256": file_sha256(fp32),
                                      "bytes": fp32.stat().st_size}}
    if int8 is not None:
        files["int8"] = {"path": int8.name, "sha256": file_sha256(int8),
                         "bytes": int8.stat().st_size}
    return {
        "format": "edge.mask-model/1",
        "model_id": f"{name}-{files['fp32']['sha256'][:8]}",
        "project_version": __version__,
        "files": files,
        "input": {"name": "image", "height": p.input_h, "width": p.input_w, "channels": 1,
                  "layout": "NCHW", "dtype": "float32"},
        "output": {"name": "prob_dynamic", "classes": ["static", "dynamic"],
                   "pyramid_levels": levels},
        "normalisation": {"mean": p.mean, "std": p.std},
        "threshold": threshold,
        "training": training,
        "metrics": metrics,
        "latency_ms": latency,
    }
