"""The belt's travel between two frames from its own texture (docs/clock.md, "The belt's own
texture").

Tracked objects measure the belt only where there are objects, and only to a pixel or so a view;
an empty stretch of belt leaves the odometer extrapolating. But every belt has texture (rubber
grain, weave, wear, stains) and it moves exactly as the belt does, so two consecutive frames of
the belt band are the same picture shifted by the belt's travel. Phase correlation finds that
shift to a fraction of a pixel from the whole band at once, objects included (they ride the
belt).

What does not move would pull the shift towards zero: the lamps' pattern, vignetting, a rail in
the band, a codec's fixed pattern. A slow running mean of the band is that static picture and is
subtracted first, and no shift under MIN_SHIFT_PX is believed at all. So this measures a moving
belt only: a stopped belt, a plain belt with nothing on it and a static scene all give no sample
(never a false stop), and the objects' tracks stay what measures a stop.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

# Along the belt, no shift under this many (downscaled) pixels a frame is believed: what does
# not move peaks at zero. At 0.5 scale, 1 px is 2 full pixels a frame: 20 cm/s at 6 px/cm and
# 60 fps, 7 cm/s at 12 px/cm and 15 fps.
MIN_SHIFT_PX = 1.0
# Across the belt, the shift of a belt's picture is zero; a peak further off is no belt.
MAX_ACROSS_PX = 1.5
# The peak must stand this many times above the correlation surface's rms: on N pixels of
# noise the largest of N normal values is about sqrt(2 ln N) (4.4 rms at 20 000 pixels).
MIN_PEAK_RMS = 10.0
# Fractions of a pixel are read this many times, each at the shift found before.
REFINE = 2
# The static picture's running mean forgets at this rate a frame: slow beside any belt's motion
# (a texture moves by its own scale in a frame or two), quick beside the lamps' drift.
STATIC_RATE = 0.02


# A band smaller than this (downscaled pixels) on either side holds too little texture.
MIN_BAND_PX = 16


def band_of(roi_mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """The bounding box (x0, y0, x1, y1) of a region-of-interest mask, or None if too small.
    Beyond the belt inside the box there is only what does not move, which the flow ignores."""
    ys, xs = np.nonzero(roi_mask)
    if len(xs) == 0:
        return None
    x0, x1, y0, y1 = int(xs.min()), int(xs.max()) + 1, int(ys.min()), int(ys.max()) + 1
    if x1 - x0 < MIN_BAND_PX or y1 - y0 < MIN_BAND_PX:
        return None
    return x0, y0, x1, y1


class BeltFlow:
    """One camera's belt travel between consecutive frames, from the downscaled grey frame."""

    def __init__(self, band: tuple[int, int, int, int], axis: tuple[float, float],
                 px_per_cm: float) -> None:
        """`band`: x0, y0, x1, y1 of the belt band in the downscaled image; `axis`: the image
        direction of travel (unit, image axes); `px_per_cm`: of the downscaled image."""
        x0, y0, x1, y1 = band
        self._rect = (slice(y0, y1), slice(x0, x1))
        self._axis = axis
        self._px_per_cm = px_per_cm
        self._window = cv2.createHanningWindow((x1 - x0, y1 - y0), cv2.CV_32F)
        self._static: np.ndarray | None = None
        self._frames: list[_Seen] = []  # the last two frames seen, the static picture taken out
        # Correlation-surface offsets (rows, columns) of each cell, wrapped to +-half.
        h, w = y1 - y0, x1 - x0
        dy = np.fft.ifftshift(np.arange(h) - h // 2)[:, None].astype(np.float32)
        dx = np.fft.ifftshift(np.arange(w) - w // 2)[None, :].astype(np.float32)
        along = dx * axis[0] + dy * axis[1]
        across = dx * axis[1] - dy * axis[0]
        allowed = (np.abs(along) >= MIN_SHIFT_PX) & (np.abs(across) <= MAX_ACROSS_PX)
        self._cells = np.flatnonzero(allowed)  # a few rows (or columns) along the belt
        # Each spectrum cell's frequency (cycles a pixel) on each axis, for the phase ramps.
        self._fx = np.fft.fftfreq(w)
        self._fy = np.fft.fftfreq(h)
        self.measured = 0
        self.refused = 0

    def see(self, grey: np.ndarray, t: float) -> None:
        """Take this camera's frame at t (every frame, so that the static picture and the
        previous frame are at hand when `measure` is asked)."""
        band = grey[self._rect].astype(np.float32)
        if self._static is None or self._static.shape != band.shape:
            self._static = band.copy()
            self._frames = []
            return
        self._static += STATIC_RATE * (band - self._static)
        moving = (band - self._static) * self._window
        self._frames = [*self._frames[-1:], _Seen(t, moving)]

    def measure(self) -> float | None:
        """The belt's speed (cm/s, positive along the direction of travel) from the frame
        before the last one seen to the last, or None where the picture does not show it."""
        if len(self._frames) < 2:
            return None
        prev, last = self._frames
        if last.t <= prev.t:
            return None
        shift = self._shift(prev.spectrum(), last.spectrum())
        if shift is None:
            self.refused += 1
            return None
        self.measured += 1
        along = shift[0] * self._axis[0] + shift[1] * self._axis[1]
        return along / self._px_per_cm / (last.t - prev.t)

    def _shift(self, a: np.ndarray, b: np.ndarray) -> tuple[float, float] | None:
        """Where b is a shifted (x, y) in pixels: the phase correlation's peak among the
        allowed shifts, refined to a fraction of a pixel; None where no peak stands out."""
        cross: np.ndarray = cv2.mulSpectrums(b, a, 0, conjB=True)
        mag: np.ndarray = cv2.magnitude(cross[..., 0], cross[..., 1])
        cross = cross / (mag + np.float32(1e-9))[..., None]  # the phase alone
        surface = cv2.idft(cross, flags=cv2.DFT_REAL_OUTPUT | cv2.DFT_SCALE)
        rms = cv2.norm(surface) / math.sqrt(surface.size)
        if rms <= 0.0:
            return None
        h, w = surface.shape
        i = int(self._cells[int(np.argmax(surface.ravel()[self._cells]))])
        r, c = divmod(i, w)
        peak = float(surface[r, c])
        if peak < MIN_PEAK_RMS * rms:
            return None
        # A true peak, not the flank of one at a shift too small to believe.
        near = surface[np.ix_([(r - 1) % h, r, (r + 1) % h], [(c - 1) % w, c, (c + 1) % w])]
        if peak < float(near.max()):
            return None
        dx = float(c if c <= w // 2 else c - w)
        dy = float(r if r <= h // 2 else r - h)
        # To a fraction of a pixel: a parabola through a peak and its neighbours is pulled
        # towards the whole pixel (0.06 px at a quarter, 2 % of a 3 px step, and it would
        # add up in the odometer), but not at a shift of zero, where the peak is symmetric.
        # So the shift found so far is taken out of the spectrum as a phase ramp and what is
        # left, a fraction of a pixel, is read at zero; twice, as the first read is biased too.
        spectrum = cross.view(np.complex64)[..., 0]
        steps = np.array([-1.0, 0.0, 1.0])
        for _ in range(REFINE):
            # The ramp is separable, so the nine values of the surface around zero are two
            # small matrix products, not a transform.
            ex = np.exp(2j * np.pi * self._fx[:, None] * (dx + steps[None, :])).astype(np.complex64)
            ey = np.exp(2j * np.pi * self._fy[:, None] * (dy + steps[None, :])).astype(np.complex64)
            z = (ey.T @ spectrum @ ex).real  # z[j, i]: the surface at (steps[i], steps[j])
            dx += _vertex(float(z[1, 0]), float(z[1, 1]), float(z[1, 2]))
            dy += _vertex(float(z[0, 1]), float(z[1, 1]), float(z[2, 1]))
        if abs(dx * self._axis[0] + dy * self._axis[1]) < MIN_SHIFT_PX:
            return None
        return dx, dy


class _Seen:
    """One frame's band, less the static picture, windowed; its spectrum made when first asked
    (only frames that no whole view measured, and the frames before them, need one)."""

    def __init__(self, t: float, moving: np.ndarray) -> None:
        self.t = t
        self._moving: np.ndarray | None = moving
        self._spectrum: np.ndarray | None = None

    def spectrum(self) -> np.ndarray:
        if self._spectrum is None:
            assert self._moving is not None
            self._spectrum = cv2.dft(self._moving, flags=cv2.DFT_COMPLEX_OUTPUT)
            self._moving = None
        return self._spectrum


def _vertex(lo: float, mid: float, hi: float) -> float:
    """The vertex of the parabola through three equally spaced values, from the middle one."""
    den = lo - 2.0 * mid + hi
    return 0.0 if den >= 0 else 0.5 * (lo - hi) / den
