"""training_offline.rehead: the softmax head rewritten as a sigmoid gives the same probability."""

from __future__ import annotations

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

from edge.errors import EdgeError
from training_offline.rehead import sigmoid_head


def _softmax_graph(seed: int = 0) -> onnx.ModelProto:
    """image (1,1,8,12) -> 3x3 conv to 2 class logits -> Softmax(axis 1) -> Slice channel 1, the
    tail torch.onnx.export wrote for ``softmax(logits, 1)[:, 1:2]``."""
    rng = np.random.default_rng(seed)
    w = numpy_helper.from_array(rng.normal(0, 1, (2, 1, 3, 3)).astype(np.float32), "w")
    b = numpy_helper.from_array(rng.normal(0, 1, 2).astype(np.float32), "b")

    def const(name: str, v: int) -> onnx.NodeProto:
        return helper.make_node("Constant", [], [name],
                                value=numpy_helper.from_array(np.array([v], np.int64), name))

    nodes = [helper.make_node("Conv", ["image", "w", "b"], ["logits"], pads=[1, 1, 1, 1]),
             helper.make_node("Softmax", ["logits"], ["soft"], axis=1),
             const("s", 1), const("e", 2), const("a", 1), const("st", 1),
             helper.make_node("Slice", ["soft", "s", "e", "a", "st"], ["prob_dynamic"])]
    g = helper.make_graph(nodes, "g",
                          [helper.make_tensor_value_info("image", TensorProto.FLOAT,
                                                         [1, 1, 8, 12])],
                          [helper.make_tensor_value_info("prob_dynamic", TensorProto.FLOAT,
                                                         [1, 1, 8, 12])], [w, b])
    return helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])


def _run(model: onnx.ModelProto, x: np.ndarray) -> np.ndarray:
    sess = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    return np.asarray(sess.run(["prob_dynamic"], {"image": x})[0])


def test_the_sigmoid_head_gives_the_softmax_probability() -> None:
    old = _softmax_graph()
    new = sigmoid_head(_softmax_graph())
    assert [n.op_type for n in new.graph.node].count("Softmax") == 0
    assert "Sigmoid" in [n.op_type for n in new.graph.node]
    rng = np.random.default_rng(1)
    for scale in (0.1, 1.0, 10.0):  # margins small and large (saturated probabilities)
        x = (rng.normal(0, scale, (1, 1, 8, 12))).astype(np.float32)
        a, b = _run(old, x), _run(new, x)
        assert a.shape == b.shape == (1, 1, 8, 12)
        np.testing.assert_allclose(b, a, atol=1e-6)


def test_a_graph_without_the_softmax_tail_is_refused() -> None:
    m = sigmoid_head(_softmax_graph())  # already rewritten
    with pytest.raises(EdgeError, match="not Slice\\(Softmax"):
        sigmoid_head(m)
