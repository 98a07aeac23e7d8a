"""What the belt itself looks like at each pixel, and how much it varies there.

A moving belt shows every pixel a stream of belt surface: grain, wear, seams, stains. Averaged over
time, a pixel's mean is the belt's colour under that pixel's light (vignetting, rails, floor
included) and its spread is the belt's own variation there. Something on the belt is an object
only if it stands out of that spread, and by a contrast a camera can trust: a faint stain or a
seam travelling with the belt, where MOG2 does not flag it, is part of the belt's spread; produce
is not. (What MOG2 flags is kept out of the spread, marks included: the spread is the belt's
between objects.)

The model learns only where no object lies, so an object that moves slowly, or a large uniform
one whose inside looks the same frame after frame, is not learned into the belt (a per-pixel
mixture model of a static scene, MOG2, takes it in within a few seconds). Under an object the
model's mean still learns, slowly, so that a lasting change of the scene is taken in at last; its
spread does not (what lies on the belt says nothing about how the belt varies).

It runs on a coarse grid (every other pixel of the detector's image, so grid pixel (i, j) is image
pixel (2i, 2j)): blob contrast is a median over many pixels, and the grid costs a quarter of the
full one."""

from __future__ import annotations

import cv2
import numpy as np

# Learning rates per frame: the belt's mean and spread settle over a few seconds of belt at
# 30 fps; under an object the mean twenty times slower, the spread not at all.
RATE = 0.02
RATE_UNDER_OBJECT = RATE / 20
# A pixel's own spread is floored at sensor noise plus compression (grey levels, BGR distance),
# so a belt that was even for a while does not make noise look like an object.
MIN_SPREAD = 4.0
_SUM_CHANNELS = np.ones((1, 3), np.float32)


class BeltModel:
    def __init__(self, shape: tuple[int, int]) -> None:
        self.shape = shape  # (h, w) of the coarse grid
        self.mean: np.ndarray | None = None  # float32 h x w x 3, BGR
        self.var: np.ndarray | None = None  # float32 h x w, squared BGR distance
        self.frames = 0

    def coarse(self, image: np.ndarray) -> np.ndarray:
        """The detector's image (or mask) on this model's grid: every other pixel. Aliasing does
        no harm here: what is asked of the model is medians over blobs and averages over time."""
        h, w = self.shape
        if image.ndim == 3 and image.shape[:2] == (2 * h, 2 * w):
            # The same pixels (nearest neighbour at exactly half size takes pixel 2i), but
            # OpenCV copies a colour image five times faster than numpy's strided copy.
            return cv2.resize(image, (w, h), interpolation=cv2.INTER_NEAREST)
        return np.ascontiguousarray(image[: 2 * h : 2, : 2 * w : 2])

    def difference(self, coarse: np.ndarray) -> np.ndarray:
        """Each grid pixel's BGR minus the belt's mean there (float32 h x w x 3)."""
        if self.mean is None:
            return np.zeros((*self.shape, 3), np.float32)
        return np.asarray(cv2.subtract(coarse.astype(np.float32), self.mean), np.float32)

    def distance(self, difference: np.ndarray) -> np.ndarray:
        """BGR distance of each grid pixel from the belt's mean there (float32 h x w), from
        that frame's `difference`."""
        d = difference
        squared = cv2.transform(cv2.multiply(d, d), _SUM_CHANNELS)
        return np.asarray(cv2.sqrt(squared), np.float32).reshape(self.shape)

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
        under = (objects > 0).astype(np.uint8)
        belt = 1 - under
        squared = cv2.multiply(distance, distance)
        cv2.accumulateWeighted(frame, self.mean, fast, mask=belt)
        cv2.accumulateWeighted(squared, self.var, fast, mask=belt)
        # Under an object only the mean creeps on, so that a lasting change of the scene is taken
        # in at last. The spread does not: there the distance is the object's from the belt, and
        # even at the slow rate an orange's 150-200 over the ten frames it covers a pixel at 60 fps
        # raised the spread in its lane from 4 to 16, and the cucumber that followed it 15 frames
        # later (39 from the belt) was dropped as faint for its whole pass.
        cv2.accumulateWeighted(frame, self.mean, RATE_UNDER_OBJECT, mask=under)
