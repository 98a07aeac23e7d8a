"""Training augmentation: what produce on a belt really varies by, drawn per crop.

A crop is the object's rotated box turned upright, its long side across the square
(daemon/vision/crops.py). What may change from one sighting of the same object to the next is
therefore where a defect sits on the surface and how the box was fitted, not which way the object
lies: flips (the trainer's `augment`), a small turn and a small change of scale and position (the
box's angle and extent are fitted to a noisy mask each frame), and the light (belt lamps drift,
cameras differ in white balance). A defect is none of these, so the label holds under each.

Every draw comes from the trainer's numpy generator, so the schedule stays deterministic."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class Jitter:
    degrees: float = 0.0  # turn by up to this, either way
    scale: float = 0.0  # zoom by a factor within (1 + scale) either way
    shift: float = 0.0  # move by up to this share of the side, each axis
    gain: float = 0.0  # brightness x (1 + gain) either way, each channel x (1 + gain/2) more
    padding: str = "zeros"  # what a turn brings in at the corners (grid_sample's padding_mode)

    @property
    def geometric(self) -> bool:
        return bool(self.degrees or self.scale or self.shift)

    @property
    def active(self) -> bool:
        return self.geometric or bool(self.gain)


def jitter(x: torch.Tensor, rng: np.random.Generator, j: Jitter) -> torch.Tensor:
    """x (N x 3 x S x S, 0..255) each turned, zoomed, moved and relit by its own random draw.
    Black padding stays black under a gain (0 times anything), so the object's mask holds."""
    n = x.shape[0]
    if j.geometric:
        turn = np.radians(rng.uniform(-j.degrees, j.degrees, n))
        zoom = np.exp(rng.uniform(-math.log1p(j.scale), math.log1p(j.scale), n))
        move = rng.uniform(-j.shift, j.shift, (n, 2)) * 2.0  # grid units: the side is 2
        cos, sin = np.cos(turn) / zoom, np.sin(turn) / zoom
        theta = np.stack([np.stack([cos, -sin, move[:, 0]], 1),
                          np.stack([sin, cos, move[:, 1]], 1)], 1)
        grid = F.affine_grid(torch.from_numpy(theta).to(x.dtype), list(x.shape),
                             align_corners=False)
        x = F.grid_sample(x, grid, mode="bilinear", padding_mode=j.padding, align_corners=False)
    if j.gain:
        bright = rng.uniform(-math.log1p(j.gain), math.log1p(j.gain), (n, 1))
        balance = rng.uniform(-math.log1p(j.gain / 2), math.log1p(j.gain / 2), (n, 3))
        g = torch.from_numpy(np.exp(bright + balance)).to(x.dtype)
        x = (x * g[:, :, None, None]).clamp(max=255.0)
    return x


def mix_within_class(x: torch.Tensor, y: torch.Tensor, rng: np.random.Generator,
                     share: float) -> torch.Tensor:
    """That share of the crops blended with another crop of the same label in the batch:
    lam * own + (1 - lam) * other, lam within [0.5, 1), where both objects are (elsewhere the
    own crop stays, so no black padding darkens it and the mask is the own crop's). Two sound
    surfaces blended hold no defect, and a defect blended at half strength or more is still one
    (a fainter one: the pale, low-contrast bruises are what the net misses), so the label holds
    by construction; what the net can no longer do is memorise a crop."""
    n = x.shape[0]
    labels = y.numpy()
    other = np.arange(n)
    for c in np.unique(labels):
        idx = np.flatnonzero(labels == c)
        other[idx] = idx[rng.permutation(len(idx))]
    pick = rng.random(n) < share
    lam = rng.uniform(0.5, 1.0, n)
    lam = np.where(pick & (other != np.arange(n)), lam, 1.0)
    if (lam == 1.0).all():
        return x
    xo = x[torch.from_numpy(other)]
    both = (x.amax(dim=1, keepdim=True) > 0) & (xo.amax(dim=1, keepdim=True) > 0)
    w = torch.from_numpy(lam).to(x.dtype)[:, None, None, None]
    return torch.where(both, w * x + (1.0 - w) * xo, x)
