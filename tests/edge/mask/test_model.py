"""The ONNX mask provider and its manifest, on a tiny network whose answer is known exactly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from edge.errors import ModelError
from edge.mask.base import MaskProvider
from edge.mask.manifest import load_manifest, manifest_path_for
from edge.mask.model import OnnxMask, choose_precision
from edge.types import StereoFrame
from tests.edge.mask.tiny_model import write_tiny_model

H, W = 96, 128  # the frame; the network runs at 24x32


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("models")
    write_tiny_model(folder)
    return folder


def _frame(img: np.ndarray) -> StereoFrame:
    return StereoFrame(index=0, t_ns=0, left=img, right=img)


def _halves(lo: int, hi: int) -> np.ndarray:
    img = np.full((H, W), lo, np.uint8)
    img[:, : W // 2] = hi
    return img


def test_probability_is_the_known_function_of_the_normalised_pixel(model_dir: Path) -> None:
    mask = OnnxMask(load_manifest(model_dir / "tiny.json"), precision="fp32")
    assert isinstance(mask, MaskProvider)
    for v in (0, 60, 120, 127, 128, 140, 255):
        prob = mask.probability(np.full((H, W), v, np.uint8))
        x = (v / 255 - 0.5) / 0.25
        assert prob.shape == (24, 32) and prob.dtype == np.float32
        np.testing.assert_allclose(prob, 1 / (1 + np.exp(-2 * 10 * x)), atol=1e-5)


def test_mask_is_upsampled_to_the_frame_and_thresholded(model_dir: Path) -> None:
    mask = OnnxMask(load_manifest(model_dir / "tiny.json"), precision="fp32")
    m = mask.mask_for(_frame(_halves(40, 210)))
    assert m.shape == (H, W) and m.dtype == np.bool_
    assert m[:, : W // 2 - 4].all() and not m[:, W // 2 + 4 :].any()
    assert mask.model_id.startswith("tiny-") and len(mask.model_id) == len("tiny-") + 8
    times = mask.times.mean_ms()
    assert mask.times.frames == 1 and set(times) == {"resize", "infer", "upsample"}


def test_normalisation_and_threshold_come_from_the_manifest(tmp_path: Path) -> None:
    # pixel 100 = 0.39: static with mean 0.5, dynamic with mean 0.3
    path = write_tiny_model(tmp_path, int8=False, mean=0.3)
    m = OnnxMask(load_manifest(path)).mask_for(_frame(np.full((H, W), 100, np.uint8)))
    assert m.all()
    path = write_tiny_model(tmp_path / "b", int8=False, mean=0.3, threshold=0.99)
    m = OnnxMask(load_manifest(path)).mask_for(_frame(np.full((H, W), 80, np.uint8)))
    assert not m.any()  # prob = sigmoid(20 * 0.0137 / 0.25) = 0.75, below 0.99


def test_int8_gives_the_same_mask_and_auto_probes_both(model_dir: Path) -> None:
    manifest = load_manifest(model_dir / "tiny.json")
    img = _halves(30, 220)
    fp32 = OnnxMask(manifest, precision="fp32").mask_for(_frame(img))
    q = OnnxMask(manifest, precision="int8")
    assert q.precision == "int8" and set(q.probe_ms) == {"int8"}
    np.testing.assert_array_equal(q.mask_for(_frame(img)), fp32)
    auto = OnnxMask(manifest)
    assert set(auto.probe_ms) == {"fp32", "int8"}
    assert auto.precision == choose_precision(auto.probe_ms)
    assert all(ms > 0 for ms in auto.probe_ms.values())


def test_manifest_path_of_an_onnx_file() -> None:
    assert manifest_path_for(Path("m/dynamic.onnx")) == Path("m/dynamic.json")
    assert manifest_path_for(Path("m/dynamic.int8.onnx")) == Path("m/dynamic.json")


def _edit(src: Path, dst: Path, change: dict[str, object]) -> Path:
    obj = json.loads((src / "tiny.json").read_text())
    for key, value in change.items():
        node = obj
        *parents, last = key.split(".")
        for p in parents:
            node = node[p]
        if value is None:
            del node[last]
        else:
            node[last] = value
    for f in src.iterdir():
        if f.suffix == ".onnx":
            (dst / f.name).write_bytes(f.read_bytes())
    out = dst / "tiny.json"
    out.write_text(json.dumps(obj))
    return out


@pytest.mark.parametrize(("change", "words"), [
    ({"format": "edge.mask-model/9"}, "unknown manifest format"),
    ({"files.fp32.sha256": "0" * 64}, "does not match"),
    ({"files.fp32.bytes": 3}, "bytes"),
    ({"files.fp32.path": "gone.onnx"}, "does not exist"),
    ({"files.fp32": None}, "no fp32 network"),
    ({"input.channels": 3}, "input.channels"),
    ({"input.layout": "NHWC"}, "input.layout"),
    ({"input.height": "24"}, "wrong type"),
    ({"normalisation.std": 0}, "std must be > 0"),
    ({"threshold": 1.5}, "threshold"),
    ({"model_id": None}, "model_id"),
])
def test_a_bad_manifest_is_one_clear_error(
    model_dir: Path, tmp_path: Path, change: dict[str, object], words: str
) -> None:
    path = _edit(model_dir, tmp_path, change)
    with pytest.raises(ModelError) as e:
        OnnxMask(load_manifest(path))
    msg = str(e.value)
    assert words in msg and "\n" not in msg
    assert "tiny" in msg  # names the manifest or the network file


def test_a_manifest_that_does_not_fit_the_graph_is_refused(model_dir: Path,
                                                           tmp_path: Path) -> None:
    with pytest.raises(ModelError, match=r"input shape \[1, 1, 24, 32\] does not fit"):
        OnnxMask(load_manifest(_edit(model_dir, tmp_path, {"input.height": 48})))
    with pytest.raises(ModelError, match="graph has no output 'prob'"):
        OnnxMask(load_manifest(_edit(model_dir, tmp_path, {"output.name": "prob"})))
    with pytest.raises(ModelError, match="graph inputs"):
        OnnxMask(load_manifest(_edit(model_dir, tmp_path, {"input.name": "left"})))


def test_a_changed_network_file_and_a_missing_int8_are_refused(model_dir: Path,
                                                               tmp_path: Path) -> None:
    path = _edit(model_dir, tmp_path, {})
    data = bytearray((tmp_path / "tiny.onnx").read_bytes())
    data[-1] ^= 0xFF  # same size, other bytes
    (tmp_path / "tiny.onnx").write_bytes(bytes(data))
    with pytest.raises(ModelError, match=r"tiny\.onnx: sha256 .* does not match"):
        load_manifest(path)
    no_q = write_tiny_model(tmp_path / "noq", int8=False)
    with pytest.raises(ModelError, match="lists no int8 network"):
        OnnxMask(load_manifest(no_q), precision="int8")
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(ModelError, match="not readable JSON"):
        load_manifest(tmp_path / "junk.json")


def test_a_file_onnxruntime_cannot_load_is_refused(tmp_path: Path) -> None:
    path = write_tiny_model(tmp_path, int8=False)
    obj = json.loads(path.read_text())
    bad = tmp_path / "tiny.onnx"
    bad.write_bytes(b"not an onnx graph")
    import hashlib
    obj["files"]["fp32"].update(sha256=hashlib.sha256(bad.read_bytes()).hexdigest(),
                                bytes=bad.stat().st_size)
    path.write_text(json.dumps(obj))
    with pytest.raises(ModelError, match="ONNX Runtime cannot load it"):
        OnnxMask(load_manifest(path))


def test_the_probe_takes_int8_only_where_it_is_clearly_faster() -> None:
    assert choose_precision({"fp32": 8.6, "int8": 6.7}) == "fp32"  # 1.28x: the AVX2 EPYC
    assert choose_precision({"fp32": 8.6, "int8": 4.0}) == "int8"
    assert choose_precision({"fp32": 6.0, "int8": 9.0}) == "fp32"
    assert choose_precision({"int8": 9.0}) == "int8"
    assert choose_precision({"fp32": 9.0}) == "fp32"
