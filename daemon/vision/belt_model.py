"""What the belt itself looks like at each pixel, and how much it varies there.

A moving belt shows every pixel a stream of belt surface: grain, wear, seams, stains. Averaged over
time, a pixel's mean is the belt's colour under that pixel's light (vignetting, rails, floor
included) and its spread is the belt's own variation there. Something on the belt is an object
only if it stands out of that spread, and by a contrast a camera can trust: a faint stain or a
seam travelling with the belt is part of the belt's spread; produce is not.

The model learns only where no object lies, so an object that moves slowly, or a large uniform
one whose inside looks the same frame after frame, is not learned into the belt (a per-pixel
mixture model of a static scene, MOG2, takes it in within a few seconds). Under an object the
model still learns, slowly, so that a lasting change of the scene is taken in at last.

It runs on a coarse grid (every other pixel of the detector's image): blob contrast is a median
over many pixels, and the grid costs a quarter of the full one."""

from __future__ import annotations

import cv2
import numpy as np

# Learning rates per frame: the belt's mean and spread settle over a few seconds of belt at
# 30 fps; under an object, twenty times slower.
RATE = 0.02
RATE_UNDER_OBJECT = RATE / 20
# A pixel's own spread is floored at sensor noise plus compression (grey levels, BGR distance),
# so a belt that was even for a while does not make noise look like an object.
MIN_SPREAD = 4.0


class BeltModel:
    def __init__(self, shape: tuple[int, int]) -> None:
        self.shape = shape  # (h, w) of the coarse grid
        self.mean: np.ndarray | None = None  # float32 h x w x 3, BGR
        self.var: np.ndarray | None = None  # float32 h x w, squared BGR distance
        self.frames = 0

    def coarse(self, image: np.ndarray) -> np.ndarray:
        """The detector's image on this model's grid."""
        h, w = self.shape
        return cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)

    def distance(self, coarse: np.ndarray) -> np.ndarray:
        """BGR distance of each grid pixel from the belt's mean there (float32 h x w)."""
        if self.mean is None:
            return np.zeros(self.shape, np.float32)
        d = coarse.astype(np.float32) - self.mean
        return np.sqrt((d * d).sum(axis=2))

    def spread(self) -> np.ndarray:
        """The belt's own variation at each grid pixel, as a BGR distance (float32 h x w)."""
        if self.var is None:
            return np.full(self.shape, MIN_SPREAD, np.float32)
        return np.maximum(np.sqrt(self.var), MIN_SPREAD)

    def learn(self, coarse: np.ndarray, distance: np.ndarray, objects: np.ndarray) -> None:
        """Take in one frame; objects: uint8 mask of the grid (non-zero where an object lies)."""
        frame = coarse.astype(np.float32)
        self.frames += 1
        if self.mean is None or self.var is None:
            self.mean = frame.copy()
            self.var = np.full(self.shape, MIN_SPREAD**2, np.float32)
            return
        # The first frames learn fast (a running mean), so the model is usable within a second.
        fast = max(RATE, 1.0 / self.frames)
        rate = np.where(objects > 0, RATE_UNDER_OBJECT, fast).astype(np.float32)
        self.mean += rate[..., None] * (frame - self.mean)
        self.var += rate * (distance * distance - self.var)
