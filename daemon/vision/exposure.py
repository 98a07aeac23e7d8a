"""Per-frame gain that cancels light drift, flicker and exposure jumps before background models
see them.

The gain is read from the scene's steadiest pixels: rails, frame and floor beside the belt do not
move, so only the light changes them. The belt is a poor reference on its own: its median
brightness in view changes whenever a darker stretch of it, or a load of produce, comes into
view, and a gain that follows it makes the static parts flicker. Where the camera sees nothing but
belt, the steadiest pixels are belt, and the reference is the belt as before."""

from __future__ import annotations

import numpy as np

from daemon.vision.fastmedian import median

RATE = 0.05  # per frame: the reference follows a scene change within a second or two
STEADY_SHARE = 0.25  # the share of sampled pixels, least variable first, that set the gain
GAIN_RANGE = (0.25, 4.0)


class ExposureGain:
    def __init__(self) -> None:
        self._ref: np.ndarray | None = None  # float32: the normalised grey sample, averaged
        self._var: np.ndarray | None = None  # its variation over time, per pixel
        self._level = 1.0  # the reference's median: the first frame's light, kept

    def gain(self, sample: np.ndarray) -> float:
        """sample: a sparse grey sample of the frame (the same pixels every frame). Returns the
        gain that brings it back to the reference light, and takes the frame in."""
        x = sample.astype(np.float32)
        if self._ref is None or self._var is None:
            self._ref = x.copy()
            self._var = np.zeros_like(x)
            self._level = max(1.0, median(x))
            return 1.0
        # Clipped pixels stay put whatever the light does: they say nothing about the gain.
        var = np.where((self._ref > 5.0) & (self._ref < 250.0), self._var, np.inf)
        k = max(1, int(STEADY_SHARE * x.size))
        steady = np.argpartition(var, k - 1)[:k]
        ratio = x[steady] / np.maximum(self._ref[steady], 1.0)
        gain = 1.0 / max(median(ratio), 1e-3)
        gain = min(GAIN_RANGE[1], max(GAIN_RANGE[0], gain))
        d = x * gain - self._ref
        self._ref += RATE * d
        self._ref *= self._level / max(1.0, median(self._ref))
        self._var += RATE * (d * d - self._var)
        return gain
