"""The learner's network, the paper's shape: 2 convolutions, 2 poolings, 1 normalisation layer and
2 fully connected layers with ReLU, ending in two logits (kept, removed).

BatchNorm is the normalisation layer rather than the paper's local response normalisation: LRN
exports to ONNX as about a hundred If/Pad/AvgPool nodes and doubles the training cost here
(docs/method.md), BatchNorm exports as one node and folds into the convolution at inference."""

from __future__ import annotations

import torch
from torch import nn

from daemon.config import HEADS, LearnConfig

CLASSES = 2  # 0: kept, 1: removed


class GlobalPool(nn.Module):
    """Max and mean of each channel over the whole crop: where a feature appears stops
    mattering, only whether (max) and how much (mean) — a bruise is a bruise anywhere."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x.amax(dim=(2, 3)), x.mean(dim=(2, 3))], dim=1)


class ColourInput(nn.Module):
    """The net's first stage, on crops as they arrive (N x 3 x S x S, 0..255): "rgb" the colour
    itself, "centred" each pixel minus its object's own mean colour (black padding excluded, and
    kept at 0), "detail" each pixel minus its object's local mean colour (a Gaussian of
    S / DETAIL_SPAN over the object's own pixels), "ratio" each pixel's relative departure from
    that local mean, (x - m) / max(m, RATIO_FLOOR), and "rgb+centred" / "rgb+detail" /
    "rgb+ratio" the colour and one of those as six channels.

    Centred colour answers "a patch unlike the rest of this object" whatever the kind, which is
    what a bruise is (docs/learning.md, "What limits it"); it drops the absolute colour that tells
    kinds apart. Detail also drops the object's smooth shading (the dome's bright middle and
    dark rim, the highlight's spread), which on round produce is larger than a pale bruise's
    contrast, and keeps what changes over a few pixels: a patch, its edge, a texture. But shading
    multiplies (pixel = albedo x light), and detail subtracts: a bruise at 0.6 of its skin departs
    by 40 % of the light where it lies, large in a dome's bright middle and small on its dark rim,
    and what is left of the shading grows with the brightness too. Ratio divides by the local
    mean instead, so to first order the light cancels and a bruise departs as much anywhere on
    the body; the net did no better for it on the subtle clips (docs/learning.md, "Ninth
    pass"). It lives
    inside the net, not in the main process's preprocessing, so the exported ONNX model computes
    it itself: the served model still takes crops as they are, the export's parity check covers
    it, and a model can never be fed the other input."""

    SCALE = 4.0 / 255.0  # a departure of 32 levels is 0.5, the spread of the rgb input
    DETAIL_SPAN = 8.0  # the local mean's sigma is the crop's side over this: 6 px at 48
    # Ratio in the same units as detail on a mid-grey skin (128 levels: 128 * SCALE = 2): a
    # relative departure of 1/4 is 0.5, the rgb input's spread. The bruise styles darken their
    # skin to 0.4-0.85 of its brightness (daemon/sim/bruise.py STYLES), so a brown or purple
    # bruise departs by -0.6 to -1, a pale tan one by about -0.3, rot by -1.2, wherever it lies.
    # The simulated crops' skins are darker (local mean's median 55-59 levels), so ratio spreads
    # 0.50 there against detail's 0.30; a scale of 1 was no better offline (ninth pass).
    RATIO_SCALE = 2.0
    # The local mean is floored at this many levels before dividing: the camera's noise (about 2
    # levels) over 32 is 6 %, under the faintest bruise's 15 %, where a near-black channel (a
    # tomato's blue, a shadowed rim) would turn noise into departures as large as a bruise's.
    # Under the floor the ratio is detail over 32 levels, so it stays continuous and a flat
    # patch stays 0; padding is 0 whatever the floor.
    RATIO_FLOOR = 32.0
    LOCAL = ("detail", "rgb+detail", "ratio", "rgb+ratio")  # the modes with a local mean

    def __init__(self, mode: str, size: int = 48, span: float = DETAIL_SPAN) -> None:
        super().__init__()
        self.mode = mode
        self.channels = 3 if mode in ("rgb", "centred", "detail", "ratio") else 6
        sigma = size / span
        offset = torch.arange(size, dtype=torch.float32)
        offset = offset[:, None] - offset[None, :]
        taps = torch.exp(-0.5 * (offset / sigma) ** 2) * (offset.abs() <= int(3 * sigma))
        # The Gaussian as a banded S x S matrix, so that blurring rows and columns is two matrix
        # products: in ONNX Runtime grouped convolutions cost 1 ms more for 8 crops, these 0.25.
        self.register_buffer("blur", taps / taps[size // 2].sum(), persistent=False)
        self.blur: torch.Tensor

    def _local_mean(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        both = torch.cat([x * mask, mask], dim=1)
        both = torch.matmul(torch.matmul(self.blur, both), self.blur)  # symmetric: B X B^T
        return both[:, :3] / both[:, 3:].clamp(min=1e-3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        rgb = x * (1.0 / 255.0) - 0.5
        if self.mode == "rgb":
            return rgb
        mask = (x.amax(dim=1, keepdim=True) > 0).to(x.dtype)
        if self.mode in self.LOCAL:
            mean = self._local_mean(x, mask)
        else:
            mean = (x * mask).sum(dim=(2, 3), keepdim=True) / mask.sum(
                dim=(2, 3), keepdim=True).clamp(min=1.0)
        if self.mode in ("ratio", "rgb+ratio"):
            departure = (x - mean) * mask / mean.clamp(min=self.RATIO_FLOOR) * self.RATIO_SCALE
        else:
            departure = (x - mean) * mask * self.SCALE
        return departure if self.mode in ("centred", "detail", "ratio") else torch.cat(
            [rgb, departure], dim=1)


class ProduceNet(nn.Module):
    """head: what the fully connected layers see of the second convolution. "flat" is the
    paper's (its 2x2 max-pooled map, flattened: where things are). "flat+max" adds each
    channel's maximum over the whole map, and "flat+anomaly" adds to the removed logit the
    maximum over the map of a 1x1 convolution's score: a 3 % bruise is then one strong place, not
    3 % of an average that 97 % sound skin dilutes. dropout zeroes that share of the fully
    connected layer's inputs while training (applied in forward, so no layer numbers move and a
    checkpoint loads either way)."""

    def __init__(
        self, size: int, kernel: int, conv1: int, conv2: int, fc: int, global_pool: bool = False,
        colour: str = "rgb", head: str = "flat", dropout: float = 0.0,
        detail_span: float = ColourInput.DETAIL_SPAN,
    ) -> None:
        super().__init__()
        self.colour = ColourInput(colour, size, detail_span)
        if head not in HEADS:
            raise ValueError(f"head {head!r} is not one of {HEADS}")
        self.head = head
        self.dropout = dropout
        # The pooling is the last module of `features`, as before the heads existed, so the
        # layers keep their numbers (features.0, .3, .4) in checkpoints.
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
        if head == "flat+max":
            flat += conv2
        self.classifier = nn.Sequential(
            nn.Flatten(),
            nn.Linear(flat, fc),
            nn.ReLU(inplace=True),
            nn.Linear(fc, CLASSES),
        )
        if head == "flat+anomaly":
            self.anomaly = nn.Conv2d(conv2, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # Pixels arrive as 0..255 so that the exported model takes crops as they are.
        h = self.features[:-1](self.colour(x))
        pooled = torch.flatten(self.features[-1](h), 1)
        if self.head == "flat+max":
            pooled = torch.cat([pooled, h.amax(dim=(2, 3))], dim=1)
        if self.dropout:
            pooled = nn.functional.dropout(pooled, self.dropout, self.training)
        z = self.classifier(pooled)
        if self.head == "flat+anomaly":
            score = self.anomaly(h).amax(dim=(2, 3))  # N x 1: the most unlike place
            z = z + torch.cat([torch.zeros_like(score), score], dim=1)
        return z


def build_net(cfg: LearnConfig) -> ProduceNet:
    return ProduceNet(cfg.input_size, cfg.kernel, cfg.conv1, cfg.conv2, cfg.fc, cfg.global_pool,
                      cfg.input_colour, cfg.head, cfg.dropout, cfg.detail_span)
