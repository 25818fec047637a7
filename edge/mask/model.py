"""``--mask model|FILE.onnx``: the learned dynamic-object network, run with ONNX Runtime.

The contract is docs/mask_model.md (``edge.mask-model/1``). Per frame:

1. **in**: the rectified left image (uint8 ``(h, w)``) is resized to the network's ``W x H``
   with ``cv2.INTER_AREA`` and normalised, ``x = (pixel / 255 - mean) / std``, into a
   float32 ``(1, 1, H, W)`` buffer reused from frame to frame;
2. **infer**: one ``session.run`` (ONNX Runtime releases the GIL while it runs, so ORB
   extraction proceeds in the other threads meanwhile);
3. **out**: ``prob_dynamic`` ``(1, 1, H, W)`` is resized to ``w x h`` (``cv2.INTER_LINEAR``)
   and thresholded, ``prob > threshold`` = dynamic (the manifest's threshold unless the SLAM
   asks for its own, :mod:`edge.mask.drop_threshold`).

At start-up everything is checked before the first frame: the manifest
(:func:`edge.mask.manifest.load_manifest`), that ONNX Runtime loads every file, that the
graph's input and output have the manifest's names and sizes, and that one run on a probe
image returns a float32 ``(1, 1, H, W)`` probability. Then, unless a precision is forced, a
short timed probe on this machine picks fp32 or int8: int8 where it is clearly faster
(:data:`INT8_MIN_SPEEDUP`; how much faster depends on the CPU's integer dot-product
instructions, so it is measured, not assumed).

Session settings for a small device: full graph optimisation, ``intra_op`` threads as given
(default 1: the ORB threads need the other cores), one inter-op thread, sequential execution,
and no spinning worker threads (a spinning pool burns the CPU time ORB needs).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
import onnxruntime as ort
from numpy.typing import NDArray

from edge.errors import ModelError
from edge.mask import area
from edge.mask.drop_threshold import check_threshold
from edge.mask.manifest import PRECISIONS, ModelManifest
from edge.mask.margin import grow
from edge.types import BoolMask, GrayImage, StereoFrame

log = logging.getLogger(__name__)

F32 = NDArray[np.float32]
#: Runs per precision in the start-up probe (after two warm-up runs); the median is compared.
PROBE_RUNS = 12
#: The probe takes int8 only where it is at least this much faster than fp32. int8's masks
#: differ a little from fp32's (IoU within 0.006 since the image pooling stays in float; before,
#: 0.02), and at the default of a mask every 2nd frame the network is a small part of the loop:
#: on the AVX2 EPYC int8 was 1.28x faster and saved 2.5 % of the loop's CPU. The long stereo
#: suite is now the same with either, but the 120-frame veryhard_dragon sample is still worse
#: with int8 (BENCHMARKS.md, 2026-12-21, fifth and sixth sittings).
INT8_MIN_SPEEDUP = 1.5


def choose_precision(probe_ms: dict[str, float]) -> str:
    """The precision the start-up probe keeps: int8 if it was timed at least
    :data:`INT8_MIN_SPEEDUP` times faster than fp32, else fp32 (the only one timed, if one)."""
    if "fp32" in probe_ms and "int8" in probe_ms:
        return "int8" if probe_ms["fp32"] >= INT8_MIN_SPEEDUP * probe_ms["int8"] else "fp32"
    return next(iter(probe_ms))


@dataclass
class MaskTimes:
    """Running sums of the provider's own stages (milliseconds) and the frame count."""

    frames: int = 0
    sum_ms: dict[str, float] = field(default_factory=lambda: {"resize": 0.0, "infer": 0.0,
                                                              "upsample": 0.0})

    def mean_ms(self) -> dict[str, float]:
        """Mean milliseconds per frame of ``resize``, ``infer`` and ``upsample`` (+threshold)."""
        return {k: v / max(self.frames, 1) for k, v in self.sum_ms.items()}


def session_options(threads: int) -> ort.SessionOptions:
    """ONNX Runtime settings for a small multi-core CPU shared with the ORB threads."""
    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.add_session_config_entry("session.inter_op.allow_spinning", "0")
    so.log_severity_level = 3
    return so


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return text[0][:200] if text else type(e).__name__


class OnnxMask:
    """Dynamic masks from the network a manifest describes.

    Args:
        manifest: a checked manifest (:func:`edge.mask.manifest.load_manifest`).
        precision: ``"auto"`` (timed probe), ``"fp32"`` or ``"int8"``.
        threads: ONNX Runtime intra-op threads (>= 1).
        threshold: the probability above which a pixel is dynamic; None: the manifest's.

    Attributes:
        model_id: the manifest's ``model_id`` (published with every mask and status message).
        threshold: the probability above which a pixel is dynamic.
        precision: the precision in use (``"fp32"`` or ``"int8"``).
        probe_ms: median milliseconds per inference of each precision timed at start-up (only
            the forced one, timed the same way, when ``precision`` is forced).
        times: the per-stage times of the frames so far.

    Raises:
        ModelError: int8 forced but not in the manifest, a file ONNX Runtime cannot load, a
            graph whose input/output differ from the manifest, or an output of the wrong shape.
    """

    def __init__(self, manifest: ModelManifest, precision: str = "auto", threads: int = 1,
                 threshold: float | None = None) -> None:
        if precision not in ("auto", *PRECISIONS):
            raise ModelError(None, f"--mask-precision must be auto, fp32 or int8, "
                                   f"not {precision!r}")
        if threads < 1:
            raise ModelError(None, f"--mask-threads must be at least 1, got {threads}")
        if precision == "int8" and "int8" not in manifest.files:
            raise ModelError(manifest.path, "--mask-precision int8: the manifest lists no int8 "
                                            "network (files.int8)")
        self.manifest = manifest
        self.model_id = manifest.model_id
        self.threshold = manifest.threshold if threshold is None else check_threshold(threshold)
        self.threads = threads
        wanted = list(manifest.files) if precision == "auto" else [precision]
        self._sessions = {p: self._open(p, threads) for p in wanted}
        h, w = manifest.height, manifest.width
        self._input = np.zeros((1, 1, h, w), dtype=np.float32)
        self._scale = 1.0 / (255.0 * manifest.std)  # x = pixel * scale - offset
        self._offset = manifest.mean / manifest.std
        area.warm_up()
        self.probe_ms = self._probe()
        self.precision = choose_precision(self.probe_ms)
        self._session = self._sessions[self.precision]
        self._sessions = {self.precision: self._session}  # free the other one
        self.times = MaskTimes()
        self._kernels: dict[tuple[int, int], np.ndarray] = {}
        probe = ", ".join(f"{p} {ms:.2f} ms" for p, ms in self.probe_ms.items())
        log.info("mask model %s: %s (%s), input %dx%d, %d thread(s)", self.model_id,
                 self.precision, probe, w, h, threads)

    # -- start-up -------------------------------------------------------------------------------
    def _open(self, precision: str, threads: int) -> ort.InferenceSession:
        m = self.manifest
        path = m.files[precision].path
        try:
            sess = ort.InferenceSession(str(path), sess_options=session_options(threads),
                                        providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own (pybind) exception types
            raise ModelError(path, f"ONNX Runtime cannot load it: {_first_line(e)}") from e
        inputs = sess.get_inputs()
        if len(inputs) != 1 or inputs[0].name != m.input_name:
            names = [i.name for i in inputs]
            raise ModelError(path, f"graph inputs {names}; the manifest {m.path} says one input "
                                   f"{m.input_name!r}")
        if inputs[0].type != "tensor(float)":
            raise ModelError(path, f"input {m.input_name!r} is {inputs[0].type}, not float32")
        want = (1, 1, m.height, m.width)
        shape = tuple(inputs[0].shape)
        if len(shape) != 4 or any(isinstance(d, int) and d != e for d, e in zip(shape, want,
                                                                               strict=True)):
            raise ModelError(path, f"input shape {list(shape)} does not fit the manifest's "
                                   f"{list(want)} ({m.path})")
        outs = [o.name for o in sess.get_outputs()]
        if m.output_name not in outs:
            raise ModelError(path, f"graph has no output {m.output_name!r} (outputs: {outs})")
        return sess

    def _probe(self) -> dict[str, float]:
        """Median ms per inference of each open session on a fixed probe image (runs of the
        precisions interleaved); checks the output's shape and type on the first run."""
        m = self.manifest
        rng = np.random.default_rng(0)
        img = rng.integers(0, 256, (m.height, m.width), dtype=np.uint8)
        self._shrink(img)
        for p, sess in self._sessions.items():
            prob = self._run(sess)
            if prob.shape != (1, 1, m.height, m.width) or prob.dtype != np.float32:
                raise ModelError(m.files[p].path, f"output {m.output_name!r} is {prob.dtype} "
                                 f"{list(prob.shape)}, not float32 [1, 1, {m.height}, {m.width}]")
            self._run(sess)
        # Interleaved, so that load from other processes hits both precisions alike.
        times: dict[str, list[float]] = {p: [] for p in self._sessions}
        for _ in range(PROBE_RUNS):
            for p, sess in self._sessions.items():
                t0 = time.perf_counter()
                self._run(sess)
                times[p].append((time.perf_counter() - t0) * 1e3)
        return {p: float(np.median(t)) for p, t in times.items()}

    def _run(self, sess: ort.InferenceSession) -> F32:
        m = self.manifest
        try:
            (prob,) = sess.run([m.output_name], {m.input_name: self._input})
        except Exception as e:  # a graph that loads but cannot run on its declared input
            raise ModelError(m.path, f"inference failed: {_first_line(e)}") from e
        return np.asarray(prob)

    def _shrink(self, left: GrayImage) -> None:
        """``left`` into the network's input: shrunk (:mod:`edge.mask.area`), normalised."""
        area.shrink_normalised(left, self._input[0, 0], self._scale, self._offset)

    # -- per frame ------------------------------------------------------------------------------
    def probability(self, left: GrayImage) -> F32:
        """``prob_dynamic`` of ``left`` at the network's size, float32 ``(H, W)``; ``left``
        shrunk by area averaging on the way in (:mod:`edge.mask.area`)."""
        t0 = time.perf_counter()
        self._shrink(left)
        t1 = time.perf_counter()
        prob = self._run(self._session)[0, 0]
        t2 = time.perf_counter()
        self.times.sum_ms["resize"] += (t1 - t0) * 1e3
        self.times.sum_ms["infer"] += (t2 - t1) * 1e3
        return prob

    def mask_for(self, frame: StereoFrame) -> BoolMask:
        """Bool ``(h, w)`` dynamic mask of ``frame.left`` (upsampled, ``prob >``
        :attr:`threshold`)."""
        return self.mask_grown(frame, 0)

    def _ellipse(self, rx: int, ry: int) -> np.ndarray:
        ker = self._kernels.get((rx, ry))
        if ker is None:
            ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * rx + 1, 2 * ry + 1))
            self._kernels[(rx, ry)] = ker
        return ker

    def mask_grown(self, frame: StereoFrame, r_px: int) -> BoolMask:
        """:meth:`mask_for` grown by ``r_px`` pixels of the image (``--mask-margin``).

        The probability is dilated (a max filter over an ellipse of ``r_px`` scaled to the
        network's size) *before* it is upsampled: the network's mask has no detail finer than
        its own pixels, and the dilation costs what it costs at 320x192 instead of 1280x720
        (11 ms for a 41 px disc there). The result covers :meth:`mask_for`'s, within a network
        pixel of growing the upsampled mask itself; a margin under half a network pixel is grown
        on the upsampled mask.
        """
        left = frame.left
        prob = self.probability(left)
        t0 = time.perf_counter()
        h, w = left.shape
        m = self.manifest
        rx, ry = round(r_px * m.width / w), round(r_px * m.height / h)
        small = r_px > 0 and (rx == 0 or ry == 0)  # under half a network pixel: grow below
        if r_px > 0 and not small:
            prob = np.asarray(cv2.dilate(prob, self._ellipse(rx, ry)), np.float32)
        up = cv2.resize(prob, (w, h), interpolation=cv2.INTER_LINEAR)
        mask = up > self.threshold
        if small:
            mask = grow(mask, self._ellipse(r_px, r_px), r_px)
        self.times.sum_ms["upsample"] += (time.perf_counter() - t0) * 1e3
        self.times.frames += 1
        return mask
