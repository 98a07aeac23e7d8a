"""The learner's network, the paper's shape: 2 convolutions, 2 poolings, 1 normalisation layer and
2 fully connected layers with ReLU, ending in two logits (kept, removed).

BatchNorm is the normalisation layer rather than the paper's local response normalisation: LRN
exports to ONNX as about a hundred If/Pad/AvgPool nodes and doubles the training cost here
(docs/method.md), BatchNorm exports as one node and folds into the convolution at inference."""

from __future__ import annotations

import torch
from torch import nn

from daemon.config import LearnConfig

CLASSES = 2  # 0: kept, 1: removed


class GlobalPool(nn.Module):
    """Max and mean of each channel over the whole crop: where a feature appears stops
    mattering, only whether (max) and how much (mean) — a bruise is a bruise anywhere."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x.amax(dim=(2, 3)), x.mean(dim=(2, 3))], dim=1)


class ColourInput(nn.Module):
    """The net's first stage, on crops as they arrive (N x 3 x S x S, 0..255): "rgb" the colour
    itself, "centred" each pixel minus its object's own mean colour (black padding excluded, and
    kept at 0), "rgb+centred" both as six channels.

    Centred colour answers "a patch unlike the rest of this object" whatever the kind, which is
    what a bruise is (docs/learning.md, "What limits it"); it drops the absolute colour that tells
    kinds apart. It lives inside the net, not in the main process's preprocessing, so the
    exported ONNX model computes it itself: the served model still takes crops as they are, the
    export's parity check covers it, and a model can never be fed the other input."""

    SCALE = 4.0 / 255.0  # a departure of 32 levels is 0.5, the spread of the rgb input

    def __init__(self, mode: str) -> None:
        super().__init__()
        self.mode = mode
        self.channels = 6 if mode == "rgb+centred" else 3

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        rgb = x * (1.0 / 255.0) - 0.5
        if self.mode == "rgb":
            return rgb
        mask = (x.amax(dim=1, keepdim=True) > 0).to(x.dtype)
        mean = (x * mask).sum(dim=(2, 3), keepdim=True) / mask.sum(
            dim=(2, 3), keepdim=True).clamp(min=1.0)
        centred = (x - mean) * mask * self.SCALE
        return centred if self.mode == "centred" else torch.cat([rgb, centred], dim=1)


class ProduceNet(nn.Module):
    def __init__(
        self, size: int, kernel: int, conv1: int, conv2: int, fc: int, global_pool: bool = False,
        colour: str = "rgb",
    ) -> None:
        super().__init__()
        self.colour = ColourInput(colour)
        self.features = nn.Sequential(
            nn.Conv2d(self.colour.channels, conv1, kernel, padding=kernel // 2),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(2),
            nn.BatchNorm2d(conv1),
            nn.Conv2d(conv1, conv2, kernel, padding=kernel // 2),
            nn.ReLU(inplace=True),
            GlobalPool() if global_pool else nn.MaxPool2d(2),
        )
        flat = 2 * conv2 if global_pool else conv2 * (size // 4) * (size // 4)
        self.classifier = nn.Sequential(
            nn.Flatten(),
            nn.Linear(flat, fc),
            nn.ReLU(inplace=True),
            nn.Linear(fc, CLASSES),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # Pixels arrive as 0..255 so that the exported model takes crops as they are.
        return self.classifier(self.features(self.colour(x)))


def build_net(cfg: LearnConfig) -> ProduceNet:
    return ProduceNet(cfg.input_size, cfg.kernel, cfg.conv1, cfg.conv2, cfg.fc, cfg.global_pool,
                      cfg.input_colour)
