"""Is a decoded frame a picture at all? Only defects no camera image can show are rejected.

A busy frame (many objects, a light change, a worker's arm) is still a picture of the belt, so
nothing here compares a frame with the one before it or counts foreground. What is rejected:

- uniform: the whole frame is one value (black: lens covered, camera dead, a decoder that gave up
  at the first row; or one flat fill). Real optics and sensor noise never give a flat image of a
  scene.
- torn: the frame stops part-way: from some row on, every row is one flat mid-level fill (the
  decoder ran out of data and padded the rest), at that row the picture jumps to the fill
  across the width, and the frame before had no such fill. An even stretch of scene at the
  bottom of the view (a flat floor below a rail) is flat too, but it is there frame after frame;
  a fill clipped at black or white is exposure. Both are left alone.
- garbled: a frame of wide spread whose neighbouring pixels are no more alike than pixels far
  apart (random bytes). A lens blurs every scene over more than a pixel, so in any picture,
  however busy, the step between neighbours is small against a wide spread; only where the
  spread is sensor noise alone (an empty, even belt) are neighbours unalike, and such a spread
  is narrow.
"""

from __future__ import annotations

import cv2
import numpy as np

# Grey levels (0..255). Sensor noise alone keeps a real image's spread above these.
FLAT_STD = 2.0
# A tear must cover at least this share of the rows, so that one flat row is never one.
TORN_MIN_ROWS = 1 / 16
CLIP_MARGIN = 8  # a flat band this close to black or white is clipped exposure, not a tear
# At a tear the rows above differ from the fill by this much (grey levels) in most of the
# width's sections: a scene's flat region goes on smoothly from what lies above it.
SEAM_JUMP = 6.0
SEAM_SECTIONS = 16
SEAM_SHARE = 0.75
# Mean step between horizontal neighbours over the spread of the frame: about 1.1 for random
# bytes (the mean difference of two independent values is 2/sqrt(pi) standard deviations); a
# picture of anything stays far below, because optics blur over several pixels.
GARBLED_RATIO = 0.75
# Sensor noise stays well below this spread (random bytes: 74); above it, a frame's spread is
# the scene's, and the scene is smooth between neighbours.
GARBLED_MIN_SPREAD = 30.0

DEFECTS = ("uniform", "torn", "garbled")


class FrameCheck:
    """One per stream: a tear is told from an even scene by the frame before it."""

    def __init__(self) -> None:
        self._accepted = 0
        self._tail = float("nan")  # the flat tail's level in the last accepted frame, if any

    def defect(self, image: np.ndarray) -> str | None:
        """The defect that makes this frame no picture (one of DEFECTS), or None. The first
        frame of a stream has nothing before it and is never taken for torn."""
        found, tail = _inspect(image)
        if found == "torn" and (self._accepted == 0 or abs(tail - self._tail) < SEAM_JUMP):
            found = None  # the same flat tail as before: the scene, not a tear
        if found is None:
            self._accepted += 1
            self._tail = tail
        return found


def _inspect(image: np.ndarray) -> tuple[str | None, float]:
    """(defect or None, level of a flat tail with a seam above it, or NaN)."""
    if image.size == 0:
        return "uniform", float("nan")
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    sample = grey[::2, ::2].astype(np.float32)  # every other pixel: neighbours stay neighbours
    spread = float(sample.std())
    if spread < FLAT_STD:
        return "uniform", float("nan")
    tail = _torn_tail(sample)
    if not np.isnan(tail):
        return "torn", tail
    step = float(np.abs(np.diff(sample, axis=1)).mean())
    if spread > GARBLED_MIN_SPREAD and step > GARBLED_RATIO * spread:
        return "garbled", tail
    return None, tail


def _torn_tail(sample: np.ndarray) -> float:
    """The level of a flat mid-level fill at the bottom that the rows above jump to, or NaN."""
    h = sample.shape[0]
    min_rows = max(2, int(np.ceil(TORN_MIN_ROWS * h)))
    tail = sample[h - min_rows :]
    level = float(tail.mean())
    if float(tail.std()) >= FLAT_STD or not CLIP_MARGIN <= level <= 255 - CLIP_MARGIN:
        return float("nan")
    # The tear may start higher than the minimum band: the frame above it must be a picture.
    flat_rows = np.abs(sample.mean(axis=1) - level) < FLAT_STD
    flat_rows &= sample.std(axis=1) < FLAT_STD
    top = h - min_rows
    while top > 0 and flat_rows[top - 1]:
        top -= 1
    if top < 2 or float(sample[:top].std()) < FLAT_STD:
        return float("nan")
    above = sample[max(0, top - 2) : top].mean(axis=0)
    sections = np.array_split(above, SEAM_SECTIONS)
    jumps = sum(abs(float(sec.mean()) - level) > SEAM_JUMP for sec in sections)
    return level if jumps >= SEAM_SHARE * len(sections) else float("nan")
