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
subtracted first, and no shift under MIN_SHIFT_PX is believed at all, nor a backward one. So
this measures a moving belt only: a stopped belt, a plain belt with nothing on it and a static
scene all give no sample (never a false stop), and the objects' tracks stay what measures a
stop.

The mean must not hold the belt's own texture, or the texture where it was when the mean took
it peaks in the correlation as if it moved: so it starts as the plain average of the frames
seen (the texture, moving, averages out), nothing is measured until WARMUP frames are in it,
and it learns nothing while the picture stands still (a stopped belt), so a restart finds it
clean. (Frame differences remove the static picture exactly, with no mean, but their shared
frame puts a negative peak at zero that pulled a 3.25 px shift to 3.3-3.4.)
"""

from __future__ import annotations

import math
import statistics
from collections import deque

import cv2
import numpy as np

# Along the belt, no shift under this many (downscaled) pixels a frame is believed: what does
# not move peaks at zero. At 0.5 scale, 1 px is 2 full pixels a frame: 20 cm/s at 6 px/cm and
# 60 fps, 7 cm/s at 12 px/cm and 15 fps.
MIN_SHIFT_PX = 1.0
# The band is averaged over this many pixels across the belt before the transform: the shift
# lies along the belt, and a quarter of the cells costs a quarter (the along-belt detail, where
# the precision lies, is kept).
ACROSS_POOL = 4
# Across the belt, the shift of a belt's picture is zero; a peak further off (in pooled cells,
# 4 px) is no belt.
MAX_ACROSS_CELLS = 1
# The peak must stand this many times above the correlation surface's rms: on N cells of
# noise the largest of N normal values is about sqrt(2 ln N) (4.0 rms at 3 000 pooled cells).
MIN_PEAK_RMS = 10.0
# Fractions of a pixel are read this many times, each at the shift found before.
REFINE = 2
# The static picture's running mean forgets at this rate a frame: slow beside any belt's motion
# (a texture moves by its own scale in a frame or two), quick beside the lamps' drift.
STATIC_RATE = 0.02
# Frames in the static mean before anything is measured: the first frame's texture is then a
# twentieth of it at most.
WARMUP = 20
# A frame differs from the one before by less than this share of how much it differs from the
# static picture: the belt stands, and the mean learns nothing from it. A coarse grain moving
# 1.25 px a frame differs that little too, and its flow never warms up: no sample, which is
# safe; let through (0.02, the warm-up counting every frame), its smeared mean read 10 % low.
STILL_SHARE = 0.1


# The tracks' speed over the flow's: a frame that both measured is compared once in this many
# frames that whole views measured (a tenth of the flow's cost there), the last WINDOW of them
# kept, and the flow counts only once their median is known to MAX_STDERR, within RATIO_RANGE.
CALIBRATE_EVERY = 10
WINDOW = 200
MIN_PAIRS = 20
MAX_STDERR = 0.01
# Produce up to a fifth of the camera's height above the belt (its top seen that much larger):
# beyond that the two do not measure one belt (the flow follows something else that moves).
RATIO_RANGE = (0.8, 1.25)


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


def _quick_size(n: int) -> int:
    """The largest size up to n that OpenCV's DFT takes at its quickest."""
    while cv2.getOptimalDFTSize(n) != n:
        n -= 1
    return n


class BeltFlow:
    """One camera's belt travel between consecutive frames, from the downscaled grey frame."""

    def __init__(self, band: tuple[int, int, int, int], axis: tuple[float, float],
                 px_per_cm: float) -> None:
        """`band`: x0, y0, x1, y1 of the belt band in the downscaled image; `axis`: the image
        direction of travel (unit, image axes); `px_per_cm`: of the downscaled image."""
        x0, y0, x1, y1 = band
        along_x = axis[0] != 0.0
        # Pooled across the belt by ACROSS_POOL (the shift lies along it), then cut, centred,
        # to sizes the transform is quick at (products of 2, 3 and 5: a band 181 rows high
        # took 3.3 ms a transform against 0.39 at 180).
        pool = (1, ACROSS_POOL) if along_x else (ACROSS_POOL, 1)  # (x, y)
        w = _quick_size((x1 - x0) // pool[0])
        h = _quick_size((y1 - y0) // pool[1])
        x0 += ((x1 - x0) - w * pool[0]) // 2
        y0 += ((y1 - y0) - h * pool[1]) // 2
        self._rect = (slice(y0, y0 + h * pool[1]), slice(x0, x0 + w * pool[0]))
        self._pooled = (w, h)
        self._axis = axis
        self._px_per_cm = px_per_cm
        self._window = cv2.createHanningWindow((w, h), cv2.CV_32F)
        self._static: np.ndarray | None = None
        self._static_n = 0  # frames averaged into it (plainly, until 1 / STATIC_RATE)
        self._band: np.ndarray | None = None  # the last frame's band
        self._frames: list[_Seen] = []  # the last two frames seen, the static picture taken out
        # Correlation-surface offsets (rows, columns) of each cell, wrapped to +-half, in
        # pixels along the belt and pooled cells across it.
        dy = np.fft.ifftshift(np.arange(h) - h // 2)[:, None].astype(np.float32)
        dx = np.fft.ifftshift(np.arange(w) - w // 2)[None, :].astype(np.float32)
        along = dx * axis[0] + dy * axis[1]
        across = dx * axis[1] - dy * axis[0]
        allowed = (along >= MIN_SHIFT_PX) & (np.abs(across) <= MAX_ACROSS_CELLS)
        self._cells = np.flatnonzero(allowed)  # a few rows (or columns) along the belt
        # Each spectrum cell's frequency (cycles a pixel) on each axis, for the phase ramps.
        self._fx = np.fft.fftfreq(w)
        self._fy = np.fft.fftfreq(h)
        # The first read of each shift is at a whole pixel: its ramps, kept (`_ramps`).
        self._ramps_x: dict[float, np.ndarray] = {}
        self._ramps_y: dict[float, np.ndarray] = {}
        self.measured = 0
        self.refused = 0

    def see(self, grey: np.ndarray, t: float) -> None:
        """Take this camera's frame at t (every frame, so that the static picture and the
        previous frame are at hand when `measure` is asked)."""
        band = cv2.resize(grey[self._rect], self._pooled, interpolation=cv2.INTER_AREA)
        band = band.astype(np.float32)
        last, self._band = self._band, band
        if self._static is None:
            self._static, self._static_n = band.copy(), 1
            return
        assert last is not None
        changed = cv2.norm(band, last, cv2.NORM_L2SQR)
        if changed >= STILL_SHARE * cv2.norm(band, self._static, cv2.NORM_L2SQR):
            self._static_n += 1
            cv2.accumulateWeighted(band, self._static, max(STATIC_RATE, 1.0 / self._static_n))
        if self._static_n < WARMUP:
            self._frames = []
            return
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
        # The phase alone. (cv2.divide by both channels: numpy's division by the one,
        # broadcast, was 2.5 times as slow; the quotients are the same.)
        denom = mag + np.float32(1e-9)
        cross = cv2.divide(cross, cv2.merge((denom, denom)))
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
        for _ in range(REFINE):
            # The ramp is separable, so the nine values of the surface around zero are two
            # small matrix products, not a transform.
            ex = _ramps(self._fx, dx, self._ramps_x)
            ey = _ramps(self._fy, dy, self._ramps_y)
            z = (ey.T @ spectrum @ ex).real  # z[j, i]: the surface at (steps[i], steps[j])
            dx += _vertex(float(z[1, 0]), float(z[1, 1]), float(z[1, 2]))
            dy += _vertex(float(z[0, 1]), float(z[1, 1]), float(z[2, 1]))
        if dx * self._axis[0] + dy * self._axis[1] < MIN_SHIFT_PX:
            return None
        return dx, dy


class FlowScale:
    """The ratio of the tracks' speed to the flow's, learnt from frames that both measured.

    The flow reads the belt plane's texture (and the produce on it); the tracks read the tops
    of the produce, which a camera above the belt sees at a larger scale (by 1 / (1 - h / H)
    for produce h high under a camera H up: 9 % for 8 cm at 1 m). The odometer runs in the
    tracks' units, so the flow's samples are scaled by this ratio, and not counted at all
    until it is known."""

    def __init__(self) -> None:
        self._ratios: deque[float] = deque(maxlen=WINDOW)
        self._since = CALIBRATE_EVERY - 1  # the first frame both can measure is compared
        self.ratio: float | None = None  # tracks over flow; None while not known well enough

    def wants(self, whole_views: bool) -> bool:
        """Whether this frame needs the flow measured: every frame no whole view measured,
        and one in CALIBRATE_EVERY of the others, to compare (counts the calls)."""
        if not whole_views:
            return True
        self._since += 1
        if self._since < CALIBRATE_EVERY:
            return False
        self._since = 0
        return True

    def take(self, flow_cm_s: float | None, whole_samples: list[float]) -> float | None:
        """The flow's sample to count in the odometer, in the tracks' units. On a frame whole
        views measured (their samples given), it is compared with them instead, and None."""
        if flow_cm_s is None:
            return None
        if whole_samples:
            self._add(statistics.median(whole_samples), flow_cm_s)
            return None
        return None if self.ratio is None else flow_cm_s * self.ratio

    def _add(self, tracks_cm_s: float, flow_cm_s: float) -> None:
        if tracks_cm_s <= 0.0 or flow_cm_s <= 0.0:
            return
        self._ratios.append(tracks_cm_s / flow_cm_s)
        n = len(self._ratios)
        self.ratio = None
        if n >= MIN_PAIRS:
            mid = statistics.median(self._ratios)
            spread = 1.4826 * statistics.median(abs(r - mid) for r in self._ratios)
            if spread / math.sqrt(n) <= MAX_STDERR and RATIO_RANGE[0] <= mid <= RATIO_RANGE[1]:
                self.ratio = mid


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


_STEPS = np.array([-1.0, 0.0, 1.0])


def _ramps(freqs: np.ndarray, shift: float, kept: dict[float, np.ndarray]) -> np.ndarray:
    """The phase ramps exp(2 pi i f (shift + step)), one column for each of the three steps
    around shift. The complex exponentials cost as much as the rest of a refinement, and a
    whole-pixel shift (the first read) recurs frame after frame: those are kept in `kept`."""
    ramps = kept.get(shift)
    if ramps is None:
        ramps = np.exp(2j * np.pi * freqs[:, None] * (shift + _STEPS[None, :])).astype(np.complex64)
        if shift.is_integer():
            ramps.flags.writeable = False
            kept[shift] = ramps
    return ramps


def _vertex(lo: float, mid: float, hi: float) -> float:
    """The vertex of the parabola through three equally spaced values, from the middle one."""
    den = lo - 2.0 * mid + hi
    return 0.0 if den >= 0 else 0.5 * (lo - hi) / den
