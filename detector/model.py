"""A small anchor-free detector for one class of small objects (CenterNet-style).

Backbone: a strided stem, then depthwise-separable residual stages at strides 4, 8,
16 and 32; a light feature pyramid brings stride 32 back to stride 4, where three
heads predict per cell: the centre heatmap of drones (sigmoid), the box size
(log of width and height in pixels) and the sub-cell offset of the centre
(Zhou et al., "Objects as Points", 2019). Decoding: 3x3 max-pool peak picking,
top-k, boxes in input pixels. 0.13 M parameters; a 752x480 frame runs at about
70 frames/s on 2 CPU cores in PyTorch (``detector.infer``: channels-last, frozen graph)
and about 90 with onnxruntime.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

STRIDE = 4  # output cell size, input pixels


@dataclass(frozen=True)
class ModelConfig:
    """Widths of the network (stored with the weights)."""

    stem: int = 16
    widths: tuple[int, int, int, int] = (24, 48, 96, 160)  # strides 4, 8, 16, 32
    depths: tuple[int, int, int, int] = (1, 2, 2, 2)
    neck: int = 32

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> ModelConfig:
        return ModelConfig(
            stem=int(d["stem"]), widths=tuple(d["widths"]), depths=tuple(d["depths"]), neck=int(d["neck"])
        )


def _conv_bn(cin: int, cout: int, k: int = 3, stride: int = 1, groups: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, k, stride, k // 2, groups=groups, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class _Separable(nn.Module):
    """Depthwise 3x3 then pointwise 1x1, residual when the shape allows."""

    def __init__(self, cin: int, cout: int, stride: int = 1) -> None:
        super().__init__()
        self.dw = nn.Sequential(
            nn.Conv2d(cin, cin, 3, stride, 1, groups=cin, bias=False), nn.BatchNorm2d(cin)
        )
        self.pw = nn.Sequential(nn.Conv2d(cin, cout, 1, bias=False), nn.BatchNorm2d(cout))
        self.residual = stride == 1 and cin == cout

    def forward(self, x: Tensor) -> Tensor:
        y = self.pw(F.relu(self.dw(x)))
        return F.relu(y + x if self.residual else y)


class CenterNet(nn.Module):
    """Input ``(B,3,H,W)`` RGB in [0,1]; output ``(B,5,H/4,W/4)``: heatmap logit, log w,
    log h, offset x, offset y (H and W multiples of 32 give exact cells; others are
    fine, the pyramid resizes to the lateral sizes)."""

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        c = config or ModelConfig()
        self.config = c
        self.register_buffer("mean", torch.tensor([0.45, 0.45, 0.45]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.25, 0.25, 0.25]).view(1, 3, 1, 1))
        self.stem = nn.Sequential(_conv_bn(3, c.stem, stride=2), _conv_bn(c.stem, c.widths[0], stride=2))
        stages, cin = [], c.widths[0]
        for i, (w, d) in enumerate(zip(c.widths, c.depths)):
            blocks = [] if i == 0 else [_Separable(cin, w, stride=2)]
            blocks += [_Separable(w, w) for _ in range(d)]
            stages.append(nn.Sequential(*blocks))
            cin = w
        self.stages = nn.ModuleList(stages)
        self.lateral = nn.ModuleList(nn.Conv2d(w, c.neck, 1) for w in c.widths)
        self.smooth = nn.ModuleList(_Separable(c.neck, c.neck) for _ in c.widths[:-1])
        self.head = nn.Sequential(_Separable(c.neck, c.neck), nn.Conv2d(c.neck, 5, 1))
        with torch.no_grad():  # heatmap prior of 0.01 (focal-loss initialisation)
            self.head[-1].bias.zero_()
            self.head[-1].bias[0] = -4.6

    def forward(self, x: Tensor) -> Tensor:
        x = (x - self.mean) / self.std
        x = self.stem(x)
        feats = []
        for stage in self.stages:
            x = stage(x)
            feats.append(x)
        y = self.lateral[-1](feats[-1])
        for i in range(len(feats) - 2, -1, -1):  # top-down pyramid to stride 4
            lat = self.lateral[i](feats[i])
            y = self.smooth[i](lat + F.interpolate(y, size=lat.shape[-2:], mode="nearest"))
        return self.head(y)


def decode(out: Tensor, k: int = 20, threshold: float = 0.05) -> list[Tensor]:
    """Detections of each image of a ``(B,5,h,w)`` output: ``(n,5)`` tensors of x1, y1, x2,
    y2 (COCO continuous pixel coordinates of the input), score; highest score first."""
    heat = torch.sigmoid(out[:, 0])
    peaks = heat * (F.max_pool2d(heat[:, None], 3, 1, 1)[:, 0] == heat)
    b, h, w = heat.shape
    scores, idx = peaks.view(b, -1).topk(min(k, h * w))
    results = []
    for i in range(b):
        keep = scores[i] > threshold
        s, j = scores[i][keep], idx[i][keep]
        cells = torch.stack([j % w, j // w], dim=1).float()
        boxes = boxes_at(out[i, 1:5].reshape(4, -1)[:, j].T, cells)
        results.append(torch.cat([boxes, s[:, None]], dim=1))
    return results


def boxes_at(reg: Tensor, cells: Tensor) -> Tensor:
    """Boxes ``(n,4)`` (x1 y1 x2 y2, input pixels) from regression rows ``(n,4)`` (log w,
    log h, offset x, offset y) at output cells ``(n,2)`` (x, y)."""
    cx, cy = (cells[:, 0] + reg[:, 2]) * STRIDE, (cells[:, 1] + reg[:, 3]) * STRIDE
    w, h = reg[:, 0].exp(), reg[:, 1].exp()
    return torch.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], dim=1)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
