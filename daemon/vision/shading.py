"""How a blob's light varies across it, relative to the belt's light there.

A 3D body turns its surface from the light towards its rim, so produce is shaded; paint, a seam
or a stain lies flat on the belt and is lit exactly as the belt is. Dividing by the belt model's
mean cancels the light, the vignetting and the belt's colour."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

# The shading test ([detect] min_shading) looks at a blob's inside only, this many detector
# pixels in from its outline (the outline blends with the belt), smoothed over about as much
# (the smooth fit should follow light, not grain, stains or noise), and judges nothing with
# fewer inner pixels than this (too few to fit a surface of six terms).
SHADING_INSET = 2.0
SHADING_SMOOTH = 1.5
SHADING_MIN_PIXELS = 12


@dataclass(frozen=True)
class Shading:
    """A blob's lightness over the belt's, as fitted by a smooth (quadratic) surface."""

    spread: float  # the fit's standard deviation over its mean
    lightness: float  # its mean: < 1 darker than the belt there


def fit_shading(piece: np.ndarray, x: int, y: int, small: np.ndarray,
                belt_mean: np.ndarray) -> Shading | None:
    """How a blob's light varies across it, relative to the belt's light there: a smooth
    (quadratic) surface fitted to its lightness over the belt model's. A 3D body turns its
    surface from the light towards its rim (Lambert: a quarter turn away loses a third of the
    light), so produce is shaded; paint, a seam or a stain lies flat on the belt and is lit
    exactly as the belt is, whatever the light, the vignetting or the belt's colour. Its grain
    and worn patches are not a smooth surface and hardly move the fit. None where the blob
    has too little inside to tell. piece: the blob's mask at (x, y) in
    the detector's image small; belt_mean: the belt model's BGR mean on its grid (every other
    pixel of small)."""
    h, w = piece.shape
    pad = math.ceil(3 * SHADING_SMOOTH)
    sh, sw = small.shape[:2]
    x0, y0 = max(0, x - pad), max(0, y - pad)
    x1, y1 = min(sw, x + w + pad), min(sh, y + h + pad)
    inside = np.zeros((y1 - y0, x1 - x0), np.uint8)
    inside[y - y0 : y - y0 + h, x - x0 : x - x0 + w] = piece
    depth = cv2.distanceTransform(
        cv2.copyMakeBorder(inside, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0), cv2.DIST_L2, 3
    )[1:-1, 1:-1]
    ys, xs = np.nonzero(depth >= SHADING_INSET)
    if len(ys) < SHADING_MIN_PIXELS:
        return None
    grey = cv2.cvtColor(small[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY).astype(np.float32)
    # The belt's mean on the detector's pixels (its grid is every other pixel).
    gy = np.minimum(np.arange(y0, y1) // 2, belt_mean.shape[0] - 1)
    gx = np.minimum(np.arange(x0, x1) // 2, belt_mean.shape[1] - 1)
    belt = cv2.cvtColor(belt_mean[np.ix_(gy, gx)], cv2.COLOR_BGR2GRAY)
    smooth = (0, 0)
    ratio = (cv2.GaussianBlur(grey, smooth, SHADING_SMOOTH)[ys, xs]
             / np.maximum(cv2.GaussianBlur(belt, smooth, SHADING_SMOOTH)[ys, xs], 4.0))
    # Coordinates in units of the blob's inscribed radius: the fit alike at every blob size.
    scale = max(1.0, float(depth.max()))
    u = (xs - xs.mean()) / scale
    v = (ys - ys.mean()) / scale
    terms = np.stack([np.ones_like(u), u, v, u * u, v * v, u * v], axis=1)
    coef, *_ = np.linalg.lstsq(terms, ratio, rcond=None)
    fit = terms @ coef
    mean = max(float(np.mean(fit)), 1e-3)
    return Shading(spread=float(np.std(fit)) / mean, lightness=mean)
