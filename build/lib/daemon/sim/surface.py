"""Belt surface that moves, and the static surroundings (rails, floor) that do not.

The belt is one long periodic strip rendered once; a frame's belt band is a slice of it at the
belt's current travel, so the texture moves exactly with the objects lying on it. Its contrast is
deliberately low: seams and stains are what a background model must ignore, not what it must find.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from daemon.sim.geometry import Geometry

U8Image = NDArray[np.uint8]

_BELT_BGR = np.array([64, 68, 66], np.float32)  # dark, slightly green rubber
_LOOP_CM = 720.0  # the strip repeats like a real belt loop; long enough not to notice
_SEAM_CM = 60.0


def _periodic_noise(rng: np.random.Generator, h: int, w: int, sigma: float) -> NDArray[np.float32]:
    """Blurred noise that wraps seamlessly along x (the belt is a loop)."""
    noise = rng.standard_normal((h, w)).astype(np.float32)
    if sigma <= 0:
        return noise
    pad = int(4 * sigma) + 1
    padded = np.pad(noise, ((0, 0), (pad, pad)), mode="wrap")
    blurred = np.asarray(cv2.GaussianBlur(padded, (0, 0), sigma), np.float32)[:, pad:-pad]
    return blurred / np.float32(max(float(blurred.std()), 1e-6))


class BeltStrip:
    """The belt loop as an image strip; `window(c0)` is the 640-px slice starting at column c0."""

    def __init__(self, geometry: Geometry, rng: np.random.Generator) -> None:
        g = geometry
        h = g.belt_y1 - g.belt_y0
        self.length = round(_LOOP_CM * g.px_per_cm)
        w = self.length
        lum = 1.0 + 0.035 * _periodic_noise(rng, h, w, 0.7)  # rubber grain
        lum += 0.03 * _periodic_noise(rng, h, w, 25.0)  # uneven wear
        # Wear streaks run along the belt: invariant along x, so they look static in the image.
        streaks = cv2.GaussianBlur(rng.standard_normal((h, 1)).astype(np.float32), (0, 0), 3)
        lum += 0.02 * np.asarray(streaks, np.float32)
        lum = lum[..., None] * _BELT_BGR
        self._add_seams(lum, g.px_per_cm, rng)
        self._add_stains(lum, rng)
        strip = np.clip(lum, 0, 255).astype(np.uint8)
        # Extend by one image width so every window is a contiguous slice, never a wrap-around.
        self._strip = np.ascontiguousarray(np.concatenate([strip, strip[:, : g.width]], axis=1))
        self._width = g.width

    def _add_seams(self, img: NDArray[np.float32], px_per_cm: float,
                   rng: np.random.Generator) -> None:
        step = round(_SEAM_CM * px_per_cm)
        d = np.arange(-6, 10, dtype=np.float32)
        # A vulcanised joint: a thin dark groove with a faint raised lip just after it.
        profile = 1.0 - 0.09 * np.exp(-((d / 1.5) ** 2)) + 0.04 * np.exp(-(((d - 3.0) / 1.5) ** 2))
        w = img.shape[1]
        for x in range(int(rng.integers(0, step)), w, step):
            cols = (x + d.astype(np.int64)) % w
            img[:, cols] *= profile[None, :, None]

    def _add_stains(self, img: NDArray[np.float32], rng: np.random.Generator) -> None:
        h, w = img.shape[:2]
        for _ in range(int(rng.integers(8, 14))):
            size = int(rng.integers(30, 110))
            blob = np.zeros((2 * size, 2 * size), np.float32)
            axes = (int(size * rng.uniform(0.3, 0.8)), int(size * rng.uniform(0.2, 0.6)))
            cv2.ellipse(blob, (size, size), axes, float(rng.uniform(0, 180)), 0, 360, 1.0, -1)
            blob = np.asarray(cv2.GaussianBlur(blob, (0, 0), size / 5), np.float32)
            # Stains: slightly darker, slightly brownish (juice, soil). Faint on purpose.
            dark = rng.random() < 0.7
            tint = np.array([0.90, 0.93, 0.96] if dark else [1.06] * 3, np.float32)
            strength = float(rng.uniform(0.5, 1.0))
            x = int(rng.integers(0, w - 2 * size))
            y = int(rng.integers(-size // 2, h - size))
            ys, ye = max(y, 0), min(y + 2 * size, h)
            sub = blob[ys - y : ye - y, :, None] * strength
            img[ys:ye, x : x + 2 * size] *= 1.0 + sub * (tint - 1.0)

    def window(self, c0: int) -> U8Image:
        c = c0 % self.length
        return self._strip[:, c : c + self._width]


def surroundings(geometry: Geometry, rng: np.random.Generator) -> U8Image:
    """Static rails and floor around the belt band (band rows left black: the belt fills them)."""
    g = geometry
    img = np.zeros((g.height, g.width, 3), np.float32)
    floor = 1.0 + 0.06 * _periodic_noise(rng, g.height, g.width, 1.0)
    floor += 0.08 * _periodic_noise(rng, g.height, g.width, 30.0)
    img[:] = floor[..., None] * np.array([92, 100, 108], np.float32)  # grey-brown concrete
    rail = 18
    for top in (g.belt_y0 - rail, g.belt_y1):
        rows = np.arange(rail, dtype=np.float32) / (rail - 1)
        # A brushed aluminium tube: bright along its crest.
        shade = (150 + 60 * np.clip(np.sin(np.pi * rows), 0, 1) ** 0.7).astype(np.float32)
        img[top : top + rail] = shade[:, None, None] * np.array([1.0, 0.99, 0.97], np.float32)
        for x in range(int(rng.integers(10, 60)), g.width, 96):  # bolts
            cv2.circle(img, (x, top + rail // 2), 3, (90, 90, 95), -1, cv2.LINE_AA)
    img[g.belt_y0 : g.belt_y1] = 0
    return np.clip(img, 0, 255).astype(np.uint8)


def shading_map(geometry: Geometry, rng: np.random.Generator) -> U8Image:
    """Static multiplicative light falloff (lens vignetting, the rails' shadow on the belt edge).

    Stored as uint8 (255 = no change) so a single cv2.multiply per frame applies it together with
    the global gain.
    """
    g = geometry
    ys, xs = np.mgrid[0 : g.height, 0 : g.width].astype(np.float32)
    cx = g.width / 2 + rng.uniform(-30, 30)
    cy = g.height / 2 + rng.uniform(-20, 20)
    r2 = ((xs - cx) / (g.width / 2)) ** 2 + ((ys - cy) / (g.width / 2)) ** 2
    shade = 1.0 - 0.14 * r2
    for edge, sign in ((g.belt_y0, 1), (g.belt_y1 - 1, -1)):
        d = (ys - edge) * sign
        shade *= np.where(d >= 0, 1.0 - 0.18 * np.exp(-d / 5.0), 1.0)
    shade = np.clip(shade, 0.0, 1.0) * 255.0
    return np.repeat(shade[..., None], 3, axis=2).round().astype(np.uint8)
