"""Which side of a body its shadow falls on, learned from the bodies themselves.

A body standing on the belt takes light from the belt beside it on the side away from the light
(its cast shadow; under a diffuse light a softer darkening all round, deeper on the side away from
the strongest light). A mark, a seam or a stain lies in the belt's plane and takes no light from
anything: the belt beside it is as light on one side as on the other, up to the belt's own
mottling, which has no side. One camera's lights do not move, so every body it sees casts its
shadow the same way. That way is learned from blobs whose own shading already shows them to be
bodies; a blob lit flat (no shading) is then still a body when the belt beside it is darker on
that side than on the opposite one.

Lightness here is the image over the belt model's mean (the belt's colour under that pixel's
light), so vignetting, the belt's colour and the exposure cancel."""

from __future__ import annotations

import math

import cv2
import numpy as np

# The ring of belt judged around a blob: from just outside its outline to this far out (cm),
# split into this many sectors by direction from the blob's centre.
RING_CM = 1.0
SECTORS = 8
# A sector needs this many free belt pixels (no foreground, inside the region) to be judged,
# and every sector must be judged, or the ring says nothing.
MIN_SECTOR_PIXELS = 3
# The learned side is trusted once this many bodies gave it and their mean stands this many
# standard errors clear of zero (a belt's mottling points any way and averages out).
MIN_BODIES = 30
MIN_STANDARD_ERRORS = 3.0
# The learned side forgets over about this many bodies, so a moved lamp is taken in.
MEMORY = 2000

_ANGLES = (np.arange(SECTORS) + 0.5) * (2 * math.pi / SECTORS) - math.pi
_UNIT = np.stack([np.cos(_ANGLES), np.sin(_ANGLES)], axis=1)  # SECTORS x 2
_GREY = np.array([0.114, 0.587, 0.299], np.float32)  # BGR weights, as cv2's BGR2GRAY


def ring_lean(piece: np.ndarray, x: int, y: int, image: np.ndarray, free: np.ndarray,
              belt_mean: np.ndarray, ring_px: float) -> np.ndarray | None:
    """The vector from a blob's centre towards the lighter side of the belt around it: the sum of
    each sector's direction times how much lighter (relative to the belt's mean) its median is than
    the sectors' median. piece: the blob's mask at (x, y) in the detector's image; free: non-zero
    where the detector's image shows belt (no foreground, inside the region); belt_mean: the belt
    model's BGR mean on its grid (every other pixel). None where a sector has too little belt."""
    r = max(2, int(round(ring_px)))
    h, w = piece.shape
    ih, iw = free.shape
    x0, y0 = max(0, x - r - 1), max(0, y - r - 1)
    x1, y1 = min(iw, x + w + r + 1), min(ih, y + h + r + 1)
    body = np.zeros((y1 - y0, x1 - x0), np.uint8)
    body[y - y0 : y - y0 + h, x - x0 : x - x0 + w] = piece
    outer = cv2.dilate(body, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
    # One pixel off the outline: the outline itself blends the body with the belt.
    inner = cv2.dilate(body, np.ones((3, 3), np.uint8))
    ys, xs = np.nonzero((outer > 0) & (inner == 0) & (free[y0:y1, x0:x1] > 0))
    if len(ys) < SECTORS * MIN_SECTOR_PIXELS:
        return None
    ys_img, xs_img = ys + y0, xs + x0
    grey = image[ys_img, xs_img].astype(np.float32) @ _GREY
    gh, gw = belt_mean.shape[:2]
    belt = belt_mean[np.minimum(ys_img // 2, gh - 1), np.minimum(xs_img // 2, gw - 1)] @ _GREY
    lightness = grey / np.maximum(belt, 4.0)
    by, bx = np.nonzero(body)
    angle = np.arctan2(ys - by.mean(), xs - bx.mean())
    sector = np.minimum(((angle + math.pi) * (SECTORS / (2 * math.pi))).astype(np.int32),
                        SECTORS - 1)
    medians = np.empty(SECTORS, np.float64)
    for s in range(SECTORS):
        values = lightness[sector == s]
        if len(values) < MIN_SECTOR_PIXELS:
            return None
        medians[s] = float(np.median(values))
    return np.asarray((medians - np.median(medians)) @ _UNIT, np.float64)


class ShadowSide:
    """The side, away from the light, on which one camera's bodies darken the belt beside them."""

    def __init__(self) -> None:
        self._weight = 0.0  # bodies taken in, with forgetting
        self._sum = np.zeros(2)
        self._sum_sq = 0.0  # of the vectors' squared lengths

    def learn(self, lean: np.ndarray) -> None:
        """Take in the ring lean of a blob known to be a body (by its own shading)."""
        keep = 1.0 - 1.0 / MEMORY
        self._weight = self._weight * keep + 1.0
        self._sum = self._sum * keep + lean
        self._sum_sq = self._sum_sq * keep + float(lean @ lean)

    def towards_light(self) -> np.ndarray | None:
        """Unit vector towards the lit side (away from the shadows), or None until the bodies
        seen agree on one beyond chance."""
        if self._weight < MIN_BODIES:
            return None
        mean = self._sum / self._weight
        # Per-component variance of the leans about their mean, and its standard error.
        var = max(0.0, self._sum_sq / self._weight - float(mean @ mean)) / 2.0
        norm = float(np.hypot(*mean))
        if norm <= MIN_STANDARD_ERRORS * math.sqrt(var / self._weight):
            return None
        return np.asarray(mean / norm, np.float64)

    def shadowed(self, lean: np.ndarray) -> bool | None:
        """Whether the belt beside a blob is darker on the shadow side than on the lit side (a
        body's shadow); None while the side is not known."""
        light = self.towards_light()
        if light is None:
            return None
        return float(lean @ light) > 0.0
