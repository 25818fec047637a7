"""Step 5's network: a small DeepLabv3+ (two classes, static / dynamic) for an edge CPU.

Encoder: a MobileNetV2-style stack of inverted residual blocks (depthwise separable, expansion 4),
output stride 16 with the last stage dilated; atrous spatial pyramid pooling (1x1, three dilated
3x3 depthwise-separable branches, image pooling); decoder: the ASPP features upsampled to stride
4, joined with the stride-4 low-level features, two separable convolutions, logits upsampled to the
input. Input one grey channel (what the SLAM sees). Trained from scratch: no pretrained weights
exist here, none are downloaded.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def _cbr(cin: int, cout: int, k: int = 3, s: int = 1, d: int = 1, groups: int = 1) -> nn.Sequential:
    pad = d * (k - 1) // 2
    return nn.Sequential(nn.Conv2d(cin, cout, k, s, pad, dilation=d, groups=groups, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU6(inplace=True))


class InvertedResidual(nn.Module):
    """MobileNetV2 block: 1x1 expand, 3x3 depthwise (stride / dilation), 1x1 project."""

    def __init__(self, cin: int, cout: int, stride: int, dilation: int = 1,
                 expand: int = 4) -> None:
        super().__init__()
        mid = cin * expand
        self.body = nn.Sequential(
            _cbr(cin, mid, 1), _cbr(mid, mid, 3, stride, dilation, groups=mid),
            nn.Conv2d(mid, cout, 1, bias=False), nn.BatchNorm2d(cout))
        self.residual = stride == 1 and cin == cout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.body(x)
        return x + y if self.residual else y


def _sep(cin: int, cout: int, d: int = 1) -> nn.Sequential:
    return nn.Sequential(_cbr(cin, cin, 3, 1, d, groups=cin), _cbr(cin, cout, 1))


class ASPP(nn.Module):
    def __init__(self, cin: int, cout: int, rates: tuple[int, ...] = (2, 4, 6)) -> None:
        super().__init__()
        self.branches = nn.ModuleList([_cbr(cin, cout, 1), *[_sep(cin, cout, r) for r in rates]])
        self.pool = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Conv2d(cin, cout, 1), nn.ReLU())
        self.project = _cbr(cout * (len(rates) + 2), cout, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        feats = [b(x) for b in self.branches]
        g = self.pool(x).expand(-1, -1, x.shape[2], x.shape[3])
        return self.project(torch.cat([*feats, g], dim=1))


class DeepLabLite(nn.Module):
    """``forward(x (N,1,H,W)) -> logits (N,2,H,W)``; H, W multiples of 16."""

    def __init__(self, width: int = 16) -> None:
        super().__init__()
        w = width
        self.stem = _cbr(1, w, 3, 2)                                  # /2
        self.low = nn.Sequential(InvertedResidual(w, int(1.5 * w), 2),  # /4
                                 InvertedResidual(int(1.5 * w), int(1.5 * w), 1))
        self.mid = nn.Sequential(InvertedResidual(int(1.5 * w), 2 * w, 2),  # /8
                                 InvertedResidual(2 * w, 2 * w, 1))
        self.high = nn.Sequential(InvertedResidual(2 * w, 4 * w, 2),  # /16
                                  InvertedResidual(4 * w, 4 * w, 1, dilation=2),
                                  InvertedResidual(4 * w, 4 * w, 1, dilation=4))
        self.aspp = ASPP(4 * w, 4 * w)
        self.low_proj = _cbr(int(1.5 * w), w, 1)
        self.decoder = nn.Sequential(_sep(5 * w, 2 * w), _sep(2 * w, 2 * w))
        self.classifier = nn.Conv2d(2 * w, 2, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        size = x.shape[2:]
        low = self.low(self.stem(x))
        y = self.aspp(self.high(self.mid(low)))
        y = F.interpolate(y, size=low.shape[2:], mode="bilinear", align_corners=False)
        y = self.decoder(torch.cat([y, self.low_proj(low)], dim=1))
        return F.interpolate(self.classifier(y), size=size, mode="bilinear", align_corners=False)


def pyramid_divisor(levels: int) -> int:
    """What the input's height and width must be multiples of for ``levels`` pyramid levels
    (the network needs multiples of 16 at the coarsest)."""
    return 16 * 2 ** (levels - 1)


def prob_dynamic(net: DeepLabLite, x: torch.Tensor, levels: int = 1) -> torch.Tensor:
    """``(N,1,H,W)`` input -> ``(N,1,H,W)`` dynamic probability, the most of ``levels`` scales.

    Level ``k`` runs the network on the input averaged down by ``2**k`` and upsamples its
    probability back. A network learns an object at the sizes its training recording showed it
    (a far object, zoomed up to a few times); an object closer to the camera is many times
    larger, with a texture to match, and is found where the pyramid brings it back to those
    sizes. ``softmax(logits)[:, 1]`` of two classes is ``sigmoid(logit_dynamic -
    logit_static)``, computed as the latter (ONNX Runtime's channel softmax over the full-size
    logits cost a third of the network's time: ``training_offline.rehead``)."""
    if levels < 1:
        raise ValueError(f"pyramid levels must be at least 1, got {levels}")
    size = x.shape[2:]
    best: torch.Tensor | None = None
    for k in range(levels):
        if k:
            x = F.avg_pool2d(x, 2)
        logits = net(x)
        p = torch.sigmoid(logits[:, 1:2] - logits[:, 0:1])
        if k:
            p = F.interpolate(p, size=size, mode="bilinear", align_corners=False)
        best = p if best is None else torch.maximum(best, p)
    assert best is not None
    return best


class ProbDynamic(nn.Module):
    """The exported graph: ``image (1,1,H,W) -> prob_dynamic (1,1,H,W)``, the network over
    ``levels`` pyramid levels (:func:`prob_dynamic`)."""

    def __init__(self, net: DeepLabLite, levels: int = 1) -> None:
        super().__init__()
        self.net = net
        self.levels = levels

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return prob_dynamic(self.net, x, self.levels)
