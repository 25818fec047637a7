"""An untrained stand-in for the mask network, to measure the runtime's cost before a model exists.

    python -m bench.mask_standin OUT_DIR [--height 192 --width 320] [--width-mult 1.0]

Writes ``OUT_DIR/standin.onnx``, ``standin.int8.onnx`` (static QDQ quantisation on random
calibration images) and ``standin.json`` (an ``edge.mask-model/1`` manifest). The network is a
small DeepLabv3+ shape on a MobileNetV2-style encoder (inverted residuals, output stride 16,
a light ASPP with image pooling, a stride-4 decoder, two-class softmax inside the graph) with
*random weights*: its masks mean nothing; its inference time is what a trained network of the
same shape costs. Needs the ``train`` extra (torch, onnx).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np


def _build(width_mult: float) -> Any:
    import torch
    from torch import nn

    def c(ch: int) -> int:
        return max(8, round(ch * width_mult / 8) * 8)

    class Block(nn.Module):
        def __init__(self, cin: int, cout: int, stride: int, expand: int = 4) -> None:
            super().__init__()
            mid = cin * expand
            self.body = nn.Sequential(
                nn.Conv2d(cin, mid, 1, bias=False), nn.BatchNorm2d(mid), nn.ReLU6(),
                nn.Conv2d(mid, mid, 3, stride, 1, groups=mid, bias=False), nn.BatchNorm2d(mid),
                nn.ReLU6(), nn.Conv2d(mid, cout, 1, bias=False), nn.BatchNorm2d(cout))
            self.res = stride == 1 and cin == cout

        def forward(self, x: Any) -> Any:
            y = self.body(x)
            return x + y if self.res else y

    class Net(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.stem = nn.Sequential(nn.Conv2d(1, c(16), 3, 2, 1, bias=False),
                                      nn.BatchNorm2d(c(16)), nn.ReLU6())
            self.low = nn.Sequential(Block(c(16), c(24), 2), Block(c(24), c(24), 1))
            self.high = nn.Sequential(Block(c(24), c(32), 2), Block(c(32), c(32), 1),
                                      Block(c(32), c(64), 2), Block(c(64), c(64), 1),
                                      Block(c(64), c(96), 1))
            a = c(64)
            self.aspp1 = nn.Sequential(nn.Conv2d(c(96), a, 1, bias=False), nn.ReLU())
            self.aspp2 = nn.Sequential(nn.Conv2d(c(96), a, 3, padding=2, dilation=2,
                                                 bias=False), nn.ReLU())
            self.pool = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Conv2d(c(96), a, 1), nn.ReLU())
            self.project = nn.Sequential(nn.Conv2d(3 * a, a, 1, bias=False), nn.ReLU())
            self.skip = nn.Sequential(nn.Conv2d(c(24), 24, 1, bias=False), nn.ReLU())
            self.head = nn.Sequential(nn.Conv2d(a + 24, a, 3, padding=1, bias=False), nn.ReLU(),
                                      nn.Conv2d(a, 2, 1))

        def forward(self, x: Any) -> Any:
            f = nn.functional
            low = self.low(self.stem(x))
            hi = self.high(low)
            pooled = f.interpolate(self.pool(hi), size=hi.shape[-2:], mode="nearest")
            y = self.project(torch.cat([self.aspp1(hi), self.aspp2(hi), pooled], 1))
            y = f.interpolate(y, size=low.shape[-2:], mode="bilinear", align_corners=False)
            y = self.head(torch.cat([y, self.skip(low)], 1))
            y = f.interpolate(y, size=x.shape[-2:], mode="bilinear", align_corners=False)
            return torch.softmax(y, 1)[:, 1:2]

    return Net().eval()


def _entry(path: Path) -> dict[str, Any]:
    data = path.read_bytes()
    return {"path": path.name, "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}


def write_standin(out: Path, h: int = 192, w: int = 320, width_mult: float = 1.0) -> Path:
    """Write the three files; returns the manifest's path."""
    import torch
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quantize_static,
    )

    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(0)
    net = _build(width_mult)
    fp32 = out / "standin.onnx"
    torch.onnx.export(net, (torch.zeros(1, 1, h, w),), str(fp32), opset_version=17,
                      input_names=["image"], output_names=["prob_dynamic"], dynamo=False)

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            rng = np.random.default_rng(0)
            self._it = iter([{"image": rng.normal(0, 1, (1, 1, h, w)).astype(np.float32)}
                             for _ in range(8)])

        def get_next(self) -> dict[str, np.ndarray] | None:
            return next(self._it, None)

    int8 = out / "standin.int8.onnx"
    quantize_static(str(fp32), str(int8), Reader(), quant_format=QuantFormat.QDQ,
                    activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8)
    files = {"fp32": _entry(fp32), "int8": _entry(int8)}
    manifest = {
        "format": "edge.mask-model/1",
        "model_id": f"standin-{files['fp32']['sha256'][:8]}",
        "project_version": "0.1.0",
        "files": files,
        "input": {"name": "image", "height": h, "width": w, "channels": 1, "layout": "NCHW",
                  "dtype": "float32"},
        "output": {"name": "prob_dynamic", "classes": ["static", "dynamic"]},
        "normalisation": {"mean": 0.5, "std": 0.25},
        "threshold": 0.5,
        "training": {"recordings": [], "command": "python -m bench.mask_standin (untrained)",
                     "architecture": f"DeepLabv3+-lite, MobileNetV2-style x{width_mult}",
                     "seconds": 0.0},
        "metrics": {},
        "latency_ms": {"fp32": 0.0, "int8": 0.0, "machine": ""},
    }
    path = out / "standin.json"
    path.write_text(json.dumps(manifest, indent=2) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.mask_standin",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("out", type=Path)
    p.add_argument("--height", type=int, default=192)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--width-mult", type=float, default=1.0)
    a = p.parse_args(argv)
    print(write_standin(a.out, a.height, a.width, a.width_mult))
    return 0


if __name__ == "__main__":
    sys.exit(main())
