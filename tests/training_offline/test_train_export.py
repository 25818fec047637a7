"""Training, ONNX export (fp32 vs PyTorch, int8 vs fp32) and the manifest, on a task whose
answer is known: a bright textured disc (dynamic) on a dark textured background."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.training_offline.synthetic import textured
from training_offline.dataset import AugmentParams, Sample, augment
from training_offline.export import (
    calibration_tensors,
    export_fp32,
    export_int8,
    latency_ms,
    manifest,
    onnx_infer,
    session,
)
from training_offline.train import TrainParams, infer, train_net
from training_offline.workdir import file_sha256


def _disc_frames(n: int, seed: int) -> list[Sample]:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        bg = (textured(192, 320, seed + k, 8) // 3).astype(np.uint8)
        obj = (150 + textured(192, 320, seed + 50 + k, 3) // 3).astype(np.uint8)
        yy, xx = np.mgrid[0:192, 0:320]
        cx, cy, r = rng.uniform(60, 260), rng.uniform(50, 140), rng.uniform(20, 40)
        m = (xx - cx) ** 2 + (yy - cy) ** 2 < r * r
        out.append(Sample(np.where(m, obj, bg).astype(np.uint8), m))
    return out


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / max(1, int((a | b).sum()))


P = TrainParams(input_w=160, input_h=96, width=8, steps=120, batch=8, lr=5e-3, view=1.0)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, Path, Path]:
    net = train_net(_disc_frames(24, 0), P)
    d = tmp_path_factory.mktemp("export")
    fp32, int8 = d / "m.onnx", d / "m.int8.onnx"
    export_fp32(net, P, fp32)
    export_int8(fp32, int8, calibration_tensors([s.image for s in _disc_frames(8, 7)], P))
    return net, fp32, int8


def test_augment_keeps_image_and_mask_aligned() -> None:
    s = _disc_frames(1, 3)[0]
    rng = np.random.default_rng(0)
    for _ in range(20):
        img, m = augment(s, 96, 64, rng, AugmentParams(max_noise=0.0, brightness=0.0,
                                                       contrast=(1.0, 1.0), blur_p=0.0))
        assert img.shape == (64, 96) and m.shape == (64, 96)
        if m.any() and (~m.astype(bool)).any():
            # the disc is the bright part: mean inside well above mean outside
            assert img[m > 0].mean() > img[m == 0].mean() + 40


def test_zoomed_out_crops_keep_image_and_mask_aligned() -> None:
    s = _disc_frames(1, 3)[0]
    rng = np.random.default_rng(1)
    out = AugmentParams(max_noise=0.0, brightness=0.0, contrast=(1.0, 1.0), blur_p=0.0,
                        zoom_fraction=0.0, zoom_out_fraction=1.0, min_zoom=0.3)
    for _ in range(20):
        img, m = augment(s, 96, 64, rng, out)
        if m.any() and (~m.astype(bool)).any():
            assert img[m > 0].mean() > img[m == 0].mean() + 40


def test_mask_edge_lies_where_the_images_edge_does() -> None:
    """An object whose image is 255 inside its mask and 0 outside: after any crop, zoom or
    flip, the crop's mask is its image thresholded at one half (both resampled alike; a
    nearest-neighbour mask against a bilinear image disagrees along every edge)."""
    yy, xx = np.mgrid[0:192, 0:320]
    m = (xx - 157.3) ** 2 / 60.0 ** 2 + (yy - 93.7) ** 2 / 41.0 ** 2 < 1.0
    s = Sample(np.where(m, 255, 0).astype(np.uint8), m)
    rng = np.random.default_rng(5)
    plain = dict(max_noise=0.0, brightness=0.0, contrast=(1.0, 1.0), blur_p=0.0)
    for params in (AugmentParams(**plain), AugmentParams(**plain, zoom_out_fraction=1.0)):
        for _ in range(20):
            img, mask = augment(s, 96, 64, rng, params)
            disagree = (img > 127) != (mask > 0)
            # only ties may differ: pixels that are half object, half background
            assert np.all(np.abs(img[disagree].astype(int) - 127.5) <= 1), img[disagree]


def test_shrinking_crops_are_averaged_like_the_runtimes_resize() -> None:
    """A crop shrunk 4.7x is the area average of its pixels (what the runtime's INTER_AREA
    resize gives the network), not bilinear samples that keep the sensor noise."""
    import cv2

    noise = np.random.default_rng(0).integers(0, 256, (480, 752)).astype(np.uint8)
    s = Sample(noise, np.zeros(noise.shape, bool))
    whole = AugmentParams(max_noise=0.0, brightness=0.0, contrast=(1.0, 1.0), blur_p=0.0,
                          zoom_out_fraction=1.0, min_zoom=0.999, aspect_range=(752 / 480,) * 2)
    img, _ = augment(s, 160, 96, np.random.default_rng(0), whole)  # the whole image
    area = cv2.resize(noise, (160, 96), interpolation=cv2.INTER_AREA)
    assert abs(float(img.std()) - float(area.std())) < 0.1 * float(area.std())
    assert img.std() < 0.5 * noise.std()


def test_the_network_learns_the_task(trained: tuple[object, Path, Path]) -> None:
    net, _, _ = trained
    test = _disc_frames(6, 99)
    probs = infer(net, [s.image for s in test], P)  # type: ignore[arg-type]
    ious = [_iou(p > 0.5, s.mask) for p, s in zip(probs, test, strict=True)]
    assert np.mean(ious) > 0.7, ious


def test_onnx_matches_pytorch_and_int8_matches_fp32(trained: tuple[object, Path, Path]) -> None:
    net, fp32, int8 = trained
    test = _disc_frames(6, 123)
    images = [s.image for s in test]
    torch_p = infer(net, images, P)  # type: ignore[arg-type]
    f32 = onnx_infer(session(fp32), images, P)
    i8 = onnx_infer(session(int8), images, P)
    assert max(float(np.abs(a - b).max()) for a, b in zip(torch_p, f32, strict=True)) < 1e-4
    iou_f = np.mean([_iou(p > 0.5, s.mask) for p, s in zip(f32, test, strict=True)])
    iou_q = np.mean([_iou(p > 0.5, s.mask) for p, s in zip(i8, test, strict=True)])
    assert abs(iou_f - iou_q) < 0.03, (iou_f, iou_q)
    sess = session(fp32)
    assert [i.name for i in sess.get_inputs()] == ["image"]
    assert list(sess.get_inputs()[0].shape) == [1, 1, P.input_h, P.input_w]
    assert [o.name for o in sess.get_outputs()] == ["prob_dynamic"]
    assert latency_ms(fp32, P, runs=3) > 0
    assert int8.stat().st_size < fp32.stat().st_size


def test_every_convolution_of_the_int8_network_runs_in_int8_but_the_pooling_and_the_head(
        trained: tuple[object, Path, Path], tmp_path: Path) -> None:
    """What ONNX Runtime makes of the int8 file: every convolution in int8 (with int8
    activations, the depthwise ones stayed in float, each between a dequantise and a quantise,
    and the int8 network ran slower than fp32 on an AVX2 CPU), except the 1x1 convolution of
    each image-pooling branch (its pooled vector shifts every pixel's logit) and the 1x1
    classifier (its two logits' difference is the mask's edge), which export_int8 keeps in
    float."""
    import collections

    import onnx
    import onnxruntime as ort

    from edge.mask.model import session_options

    _, fp32, int8 = trained
    counts = {}
    for name, path in (("fp32", fp32), ("int8", int8)):
        so = session_options(1)
        so.optimized_model_filepath = str(tmp_path / f"{name}.optimised.onnx")
        ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        graph = onnx.load(so.optimized_model_filepath).graph
        counts[name] = collections.Counter(n.op_type for n in graph.node)
    n_conv, n_pool = counts["fp32"]["Conv"], counts["fp32"]["GlobalAveragePool"]
    assert n_conv > 20  # the network's own convolutions, depthwise ones among them
    assert n_pool >= 1  # one image-pooling branch per pyramid level
    n_head = 1  # one classifier (the graph here has one pyramid level)
    assert counts["int8"]["QLinearConv"] == n_conv - n_pool - n_head, counts["int8"]
    assert counts["int8"]["Conv"] == n_pool + n_head, counts["int8"]


def test_image_pooling_nodes_are_the_pool_its_convolution_and_activation(
        trained: tuple[object, Path, Path]) -> None:
    import onnx

    from training_offline.export import image_pooling_nodes

    _, fp32, _ = trained
    graph = onnx.load(str(fp32)).graph
    ops = {n.name: n.op_type for n in graph.node}
    found = image_pooling_nodes(graph)
    n_pool = sum(op == "GlobalAveragePool" for op in ops.values())
    assert n_pool >= 1
    assert sorted(ops[n] for n in found) == sorted(["GlobalAveragePool", "Conv", "Relu"] * n_pool)


def test_logit_head_nodes_are_the_classifier_and_what_follows_it(
        trained: tuple[object, Path, Path], tmp_path: Path) -> None:
    import onnx

    from training_offline.export import logit_head_nodes

    net, fp32, _ = trained
    graph = onnx.load(str(fp32)).graph
    ops = {n.name: n.op_type for n in graph.node}
    found = logit_head_nodes(graph)
    convs = [n for n in found if ops[n] == "Conv"]
    assert len(convs) == 1
    classifier = next(n for n in graph.node if n.name == convs[0])
    weight = next(t for t in graph.initializer if t.name == classifier.input[1])
    assert list(weight.dims)[:2] == [2, net.classifier.in_channels]  # type: ignore[attr-defined]
    assert "Sigmoid" in {ops[n] for n in found}
    # the same on a 3-level pyramid: one classifier per level, and nothing of the encoder
    pyr = tmp_path / "pyr.onnx"
    export_fp32(net, P, pyr, levels=3)  # type: ignore[arg-type]
    g3 = onnx.load(str(pyr)).graph
    ops3 = {n.name: n.op_type for n in g3.node}
    found3 = logit_head_nodes(g3)
    assert sum(ops3[n] == "Conv" for n in found3) == 3
    assert {ops3[n] for n in found3} <= {"Conv", "Resize", "Shape", "Slice", "Concat",
                                         "Constant", "Gather", "Unsqueeze", "Cast", "Sub",
                                         "Sigmoid", "Max", "Mul", "Div", "Floor"}


def test_manifest_follows_the_contract(trained: tuple[object, Path, Path]) -> None:
    _, fp32, int8 = trained
    man = manifest("m", fp32, int8, P, 0.5, {"recordings": []}, {}, {"fp32": 1.0})
    assert man["format"] == "edge.mask-model/1"
    assert man["model_id"] == "m-" + file_sha256(fp32)[:8]
    assert man["files"]["int8"]["sha256"] == file_sha256(int8)
    assert man["input"] == {"name": "image", "height": 96, "width": 160, "channels": 1,
                            "layout": "NCHW", "dtype": "float32"}
    assert man["output"]["name"] == "prob_dynamic"
    json.dumps(man)


# -- the pyramid: an object closer (so larger, its texture too) than any training frame ------
def _stripes_scene(seed: int, zoom: float = 1.0, h: int = 96, w: int = 160) -> Sample:
    """A disc of fine diagonal stripes (dynamic) on a texture of blocks of every size (static,
    alike at any scale); ``zoom`` > 1: the same kind of scene ``zoom`` times closer."""
    import cv2

    rng = np.random.default_rng(seed)
    sh, sw = round(h / zoom), round(w / zoom)
    bg = np.mean([textured(sh, sw, seed + c, c).astype(np.float32) for c in (2, 4, 8, 16)], 0)
    bg = (bg - bg.mean()) * 2.0 + 128
    yy, xx = np.mgrid[0:sh, 0:sw]
    stripes = np.where(((xx + yy) // 2) % 2 == 0, 60.0, 196.0)
    cx, cy = rng.uniform(0.3, 0.7) * sw, rng.uniform(0.3, 0.7) * sh
    r = rng.uniform(0.1, 0.16) * sw
    m = (xx - cx) ** 2 + (yy - cy) ** 2 < r * r
    img = np.clip(np.where(m, stripes, bg), 0, 255).astype(np.uint8)
    if zoom != 1.0:
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_NEAREST)
        m = cv2.resize(m.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
    return Sample(img, m)


@pytest.fixture(scope="module")
def stripes_net() -> object:
    # never zoomed while training: the net knows the stripes at one scale only
    return train_net([_stripes_scene(k) for k in range(24)], P,
                     aug=AugmentParams(max_zoom=1.0, zoom_out_fraction=0.0, max_noise=2.0,
                                       blur_p=0.0))


def test_the_pyramid_finds_an_object_closer_than_in_training(stripes_net: object,
                                                              tmp_path: Path) -> None:
    close = [_stripes_scene(100 + k, zoom=3.5) for k in range(6)]
    images = [s.image for s in close]

    def iou_at(levels: int) -> float:
        probs = infer(stripes_net, images, P, levels=levels)  # type: ignore[arg-type]
        return float(np.mean([_iou(p > 0.5, s.mask) for p, s in zip(probs, close, strict=True)]))

    one, two = iou_at(1), iou_at(2)
    assert one < 0.3, one  # 3.5x the stripes' period: not what the net learnt
    assert two > 0.55, two  # halved, they are again
    # the exported graph computes the same pyramid
    fp32 = tmp_path / "pyr.onnx"
    export_fp32(stripes_net, P, fp32, levels=2)  # type: ignore[arg-type]
    torch_p = infer(stripes_net, images, P, levels=2)  # type: ignore[arg-type]
    onnx_p = onnx_infer(session(fp32), images, P)
    assert max(float(np.abs(a - b).max()) for a, b in zip(torch_p, onnx_p, strict=True)) < 1e-4


def test_pyramid_levels_need_an_input_that_halves() -> None:
    import torch

    from training_offline.model import DeepLabLite, prob_dynamic, pyramid_divisor

    assert pyramid_divisor(1) == 16 and pyramid_divisor(3) == 64
    net = DeepLabLite(8).eval()
    x = torch.zeros(1, 1, 192, 320)
    assert prob_dynamic(net, x, 3).shape == (1, 1, 192, 320)
    with pytest.raises(ValueError):
        prob_dynamic(net, x, 0)


def test_superimposed_labels_are_the_union_and_keep_frames_where_nothing_fired() -> None:
    from training_offline.fit import superimpose

    a = np.zeros((2, 4, 5), np.float32)
    a[0, 1, 1] = 0.9
    b = np.zeros((2, 4, 5), np.float32)
    b[0, 2, 3] = 0.8
    b[0, 1, 2] = 0.4  # under the threshold
    labels: dict[int, np.ndarray] = {}
    superimpose(labels, list(a), 0.5)
    superimpose(labels, list(b), 0.5)
    assert sorted(labels) == [0, 1]
    assert {tuple(p) for p in np.argwhere(labels[0])} == {(1, 1), (2, 3)}
    assert not labels[1].any()  # nothing fired: an all-static sample, still trained on


def test_the_final_nets_dynamic_weight_reaches_its_training_and_only_its() -> None:
    """``--final-dynamic-weight`` sets the final net's class weight; the per-object nets keep
    theirs. And the weight does what it says: on labels no image feature explains (a random
    30 % of pixels dynamic), the net's dynamic probability tends to the weighted prior, below
    one half with weight 1 and above it with weight 8."""
    from training_offline.fit import final_params, train_params
    from training_offline.pipeline import TrainerConfig

    cfg = TrainerConfig(final_dynamic_weight=4.0, steps_final=123)
    assert final_params(cfg).dynamic_weight == 4.0
    assert final_params(cfg).steps == 123 and final_params(cfg, 7).steps == 7
    assert train_params(cfg, 10).dynamic_weight == TrainParams().dynamic_weight

    rng = np.random.default_rng(3)
    samples = [Sample(rng.integers(0, 256, (96, 160), dtype=np.uint8),
                      rng.random((96, 160)) < 0.3) for _ in range(4)]
    area: dict[float, float] = {}
    for w in (1.0, 8.0):
        p = TrainParams(160, 96, width=8, steps=60, batch=4, dynamic_weight=w, dice_weight=0.0)
        net = train_net(samples, p, aug=AugmentParams(max_zoom=1.0, zoom_out_fraction=0.0))
        probs = infer(net, [s.image for s in samples], p)
        area[w] = float(np.mean([(pr > 0.5).mean() for pr in probs]))
    assert area[1.0] < 0.2 and area[8.0] > 0.8, area
