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


class ProduceNet(nn.Module):
    def __init__(
        self, size: int, kernel: int, conv1: int, conv2: int, fc: int, global_pool: bool = False
    ) -> None:
        super().__init__()
        self.features = nn.Sequential(
            nn.Conv2d(3, conv1, kernel, padding=kernel // 2),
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
        return self.classifier(self.features(x * (1.0 / 255.0) - 0.5))


def build_net(cfg: LearnConfig) -> ProduceNet:
    return ProduceNet(cfg.input_size, cfg.kernel, cfg.conv1, cfg.conv2, cfg.fc, cfg.global_pool)
