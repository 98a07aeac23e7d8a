"""Belt surface that moves, and the static surroundings (rails, floor) that do not.

The belt is one long periodic strip rendered once; a frame's belt band is a slice of it at the
belt's current travel, so the texture moves exactly with the objects lying on it. Its contrast is
deliberately low in the default style: seams and stains are what a background model must ignore,
not what it must find. Other styles (style.py) make them strong, add painted marks, and change the
texture; all of it is drawn into the strip, so it travels with the belt.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from daemon.sim.geometry import Geometry
from daemon.sim.style import BeltLook, CameraLook, Surroundings

U8Image = NDArray[np.uint8]

_LOOP_CM = 720.0  # the strip repeats like a real belt loop; long enough not to notice
_REFERENCE_PX_PER_CM = 12.0  # the scale the px sizes below were chosen at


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
    """The belt loop as an image strip; `window(c0)` is the view-long slice from column c0."""

    def __init__(self, geometry: Geometry, rng: np.random.Generator,
                 look: BeltLook | None = None) -> None:
        g = geometry
        b = look or BeltLook()
        h = g.belt_y1 - g.belt_y0
        self.length = round(_LOOP_CM * g.px_per_cm)
        w = self.length
        lum = 1.0 + b.grain * _periodic_noise(rng, h, w, 0.7)  # rubber grain
        lum += b.wear * _periodic_noise(rng, h, w, 25.0)  # uneven wear
        # Wear streaks run along the belt: invariant along x, so they look static in the image.
        streaks = cv2.GaussianBlur(rng.standard_normal((h, 1)).astype(np.float32), (0, 0), 3)
        lum += b.streaks * np.asarray(streaks, np.float32)
        if b.texture != "rubber":
            lum += _texture(b.texture, h, w, g.px_per_cm, rng)
        lum = lum[..., None] * np.asarray(b.colour, np.float32)
        self._add_seams(lum, g.px_per_cm, b, rng)
        self._add_stains(lum, g.px_per_cm, b, rng)
        if b.marks:
            _paint_marks(lum, g.px_per_cm, b, rng)
        strip = np.clip(lum, 0, 255).astype(np.uint8)
        # Extend by one view (and a column) so every window is a contiguous slice, never a
        # wrap-around.
        self._strip = np.ascontiguousarray(np.concatenate([strip, strip[:, : g.along_px + 1]],
                                                          axis=1))
        self._width = g.along_px

    def _add_seams(self, img: NDArray[np.float32], px_per_cm: float, b: BeltLook,
                   rng: np.random.Generator) -> None:
        step = round(b.seam_every_cm * px_per_cm)
        w = img.shape[1]
        first = int(rng.integers(0, step))
        if b.seam_kind == "groove":
            d = np.arange(-6, 10, dtype=np.float32)
            # A vulcanised joint: a thin dark groove with a faint raised lip just after it.
            lip = 0.04 * (b.seam_depth / 0.09)
            profile = (1.0 - b.seam_depth * np.exp(-((d / 1.5) ** 2))
                       + lip * np.exp(-(((d - 3.0) / 1.5) ** 2)))
            for x in range(first, w, step):
                cols = (x + d.astype(np.int64)) % w
                img[:, cols] *= profile[None, :, None]
            return
        unit = px_per_cm / _REFERENCE_PX_PER_CM
        for x in range(first, w, step):
            if b.seam_kind == "lap":
                # A lap splice: an overlapping flap a few cm long, a shade lighter, with a dark
                # cut edge at its end and a slightly skewed line (splices are rarely square).
                flap = max(4, round(3.0 * px_per_cm))
                cols = np.arange(x, x + flap) % w
                img[:, cols] *= 1.0 + 0.5 * b.seam_depth
                h = img.shape[0]
                skew = rng.uniform(-0.15, 0.15)
                for y in range(h):
                    c = int(round(x + flap + skew * (y - h / 2)))
                    for k, f in ((0, 1.0 - b.seam_depth), (1, 1.0 - 0.6 * b.seam_depth)):
                        img[y, (c + k) % w] *= f
            else:  # zip: a row of metal-looking teeth across the belt
                tooth = max(2, round(6 * unit))
                h = img.shape[0]
                for y in range(0, h, 2 * tooth):
                    cols = np.arange(x, x + tooth) % w
                    img[y : y + tooth, cols] *= 1.0 - b.seam_depth
                    cols = np.arange(x + tooth, x + 2 * tooth) % w
                    img[min(h - 1, y + tooth) : y + 2 * tooth, cols] *= 1.0 + 0.6 * b.seam_depth

    def _add_stains(self, img: NDArray[np.float32], px_per_cm: float, b: BeltLook,
                    rng: np.random.Generator) -> None:
        h, w = img.shape[:2]
        unit = px_per_cm / _REFERENCE_PX_PER_CM
        for _ in range(int(rng.integers(*b.stains)) if b.stains[1] > b.stains[0] else 0):
            size = max(4, int(int(rng.integers(30, 110)) * unit))
            if 2 * size >= w or size >= h:
                continue
            blob = np.zeros((2 * size, 2 * size), np.float32)
            axes = (int(size * rng.uniform(0.3, 0.8)), int(size * rng.uniform(0.2, 0.6)))
            cv2.ellipse(blob, (size, size), axes, float(rng.uniform(0, 180)), 0, 360, 1.0, -1)
            blob = np.asarray(cv2.GaussianBlur(blob, (0, 0), size / 5), np.float32)
            # Stains: slightly darker, slightly brownish (juice, soil). Faint in the default style.
            dark = rng.random() < 0.7
            tint = np.array([0.90, 0.93, 0.96] if dark else [1.06] * 3, np.float32)
            if b.stain_strength != 1.0:
                tint = 1.0 + (tint - 1.0) * np.float32(b.stain_strength)
            strength = float(rng.uniform(0.5, 1.0))
            x = int(rng.integers(0, w - 2 * size))
            y = int(rng.integers(-size // 2, h - size))
            ys, ye = max(y, 0), min(y + 2 * size, h)
            sub = blob[ys - y : ye - y, :, None] * strength
            img[ys:ye, x : x + 2 * size] *= 1.0 + sub * (tint - 1.0)

    def window(self, c0: int, spare_columns: int = 0) -> U8Image:
        """spare_columns: columns beyond the view (1 for a sub-pixel blend of neighbours)."""
        c = c0 % self.length
        return self._strip[:, c : c + self._width + spare_columns]


def _texture(kind: str, h: int, w: int, px_per_cm: float,
             rng: np.random.Generator) -> NDArray[np.float32]:
    """Relative brightness of a belt texture beyond the plain rubber grain."""
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    if kind == "fabric":
        # A woven carcass: a fine twill, period a few mm, wrapping exactly along the loop.
        period = w / max(1, round(w / max(3.0, 0.35 * px_per_cm)))
        weave = np.cos(2 * np.pi * (xs + ys) / period) * np.cos(2 * np.pi * (xs - ys) / period)
        return (0.05 * weave).astype(np.float32)
    if kind == "cardboard":
        # Fibres and corrugation: noise stretched along the belt plus faint flutes across it.
        fibres = _periodic_noise(rng, h, w // 4, 0.8)
        fibres = np.asarray(cv2.resize(fibres, (w, h), interpolation=cv2.INTER_LINEAR), np.float32)
        flute = max(4.0, 0.8 * px_per_cm)
        return (0.04 * fibres + 0.015 * np.cos(2 * np.pi * ys / flute)).astype(np.float32)
    if kind == "pvc":
        return (-0.6 * _periodic_noise(rng, h, w, 0.7) * 0.02).astype(np.float32)
    raise ValueError(f"belt texture must be rubber, fabric, cardboard or pvc, got {kind!r}")


def _paint_marks(img: NDArray[np.float32], px_per_cm: float, b: BeltLook,
                 rng: np.random.Generator) -> None:
    """Painted marks (lines across, bars, arrows, dots), worn at the edges, in absolute colour."""
    h, w = img.shape[:2]
    colours = b.mark_colours or ((235.0, 235.0, 235.0),)
    span = min(w, int(12 * px_per_cm + 0.4 * h) + 8)  # the largest mark fits in this window
    for _ in range(b.marks):
        canvas = np.zeros((h, span), np.float32)
        x0 = int(rng.integers(0, w))  # window start on the loop; marks wrap with it
        x = 4
        kind = int(rng.integers(0, 4))
        if kind == 0:  # a line across the belt, 0.5-2 cm wide
            width = max(2, round(rng.uniform(0.5, 2.0) * px_per_cm))
            skew = rng.uniform(0.0, 0.2) * h
            pts = np.array([[x, 0], [x + width, 0], [x + width + skew, h], [x + skew, h]])
            cv2.fillPoly(canvas, [pts.astype(np.int32)], 1.0, cv2.LINE_AA)
        elif kind == 1:  # a bar, 3-10 cm by 1-3 cm
            bw = round(rng.uniform(3, 10) * px_per_cm)
            bh = round(rng.uniform(1, 3) * px_per_cm)
            y = int(rng.integers(0, max(1, h - bh)))
            cv2.rectangle(canvas, (x, y), (x + bw, y + bh), 1.0, -1)
        elif kind == 2:  # an arrow head pointing along the belt
            sz = rng.uniform(2, 5) * px_per_cm
            y = rng.uniform(sz, max(sz + 1, h - sz))
            pts = np.array([[x, y - sz], [x + 1.5 * sz, y], [x, y + sz]])
            cv2.fillPoly(canvas, [pts.astype(np.int32)], 1.0, cv2.LINE_AA)
        else:  # a round dot or a worn patch of paint
            r = round(rng.uniform(0.8, 3) * px_per_cm)
            y = int(rng.integers(r, max(r + 1, h - r)))
            cv2.circle(canvas, (x + r, y), r, 1.0, -1, cv2.LINE_AA)
        canvas = np.asarray(cv2.GaussianBlur(canvas, (0, 0), 0.8), np.float32)
        wear_noise = rng.standard_normal((h, span)).astype(np.float32)
        wear_noise = np.asarray(cv2.GaussianBlur(wear_noise, (0, 0), 0.4 * px_per_cm), np.float32)
        wear_noise /= np.float32(max(float(wear_noise.std()), 1e-6))
        # Paint wears in patches (scuffed by produce), not in speckles.
        wear = np.clip(1.0 - 0.35 * np.clip(wear_noise - 0.3, 0.0, None), 0.2, 1.0)
        a = (canvas * wear * b.mark_strength)[..., None]
        colour = np.asarray(colours[int(rng.integers(0, len(colours)))], np.float32)
        cols = (x0 + np.arange(span)) % w
        img[:, cols] = img[:, cols] * (1.0 - a) + a * colour


def surroundings(geometry: Geometry, rng: np.random.Generator,
                 look: Surroundings | None = None) -> U8Image:
    """Static rails and floor around the belt band (band rows left black: the belt fills them)."""
    g = geometry
    s = look or Surroundings()
    h, w = g.across_px, g.along_px
    img = np.zeros((h, w, 3), np.float32)
    floor = 1.0 + 0.06 * _periodic_noise(rng, h, w, 1.0)
    floor += 0.08 * _periodic_noise(rng, h, w, 30.0)
    img[:] = floor[..., None] * np.asarray(s.floor, np.float32)  # grey-brown concrete
    rail = s.rail_px
    for top in (g.belt_y0 - rail, g.belt_y1):
        if top < 0 or top + rail > h:  # a belt as wide as the view: no rails in sight
            continue
        rows = np.arange(rail, dtype=np.float32) / (rail - 1)
        # A brushed aluminium tube: bright along its crest.
        shade = (150 + 60 * np.clip(np.sin(np.pi * rows), 0, 1) ** 0.7).astype(np.float32)
        if s.rail_brightness != 1.0:
            shade *= np.float32(s.rail_brightness)
        img[top : top + rail] = shade[:, None, None] * np.asarray(s.rail, np.float32)
        for x in range(int(rng.integers(10, 60)), w, 96):  # bolts
            cv2.circle(img, (x, top + rail // 2), 3, (90, 90, 95), -1, cv2.LINE_AA)
    img[g.belt_y0 : g.belt_y1] = 0
    return np.clip(img, 0, 255).astype(np.uint8)


def shading_map(geometry: Geometry, rng: np.random.Generator, camera: CameraLook | None = None,
                edge_shadow: float = 0.18) -> tuple[U8Image, float]:
    """Static multiplicative light falloff (lens vignetting, the rails' shadow on the belt edge,
    white balance), and the gain that goes with it.

    Stored as uint8 (255 = no change) so a single cv2.multiply per frame applies it together with
    the global gain; white balance is normalised into the map, its peak returned as extra gain.
    """
    g = geometry
    c = camera or CameraLook()
    ys, xs = np.mgrid[0 : g.across_px, 0 : g.along_px].astype(np.float32)
    cx = g.along_px / 2 + rng.uniform(-30, 30)
    cy = g.across_px / 2 + rng.uniform(-20, 20)
    r2 = ((xs - cx) / (g.along_px / 2)) ** 2 + ((ys - cy) / (g.along_px / 2)) ** 2
    shade = 1.0 - c.vignette * r2
    for edge, sign in ((g.belt_y0, 1), (g.belt_y1 - 1, -1)):
        d = (ys - edge) * sign
        shade *= np.where(d >= 0, 1.0 - edge_shadow * np.exp(-d / 5.0), 1.0)
    shade = np.clip(shade, 0.0, 1.0) * 255.0
    out = np.repeat(shade[..., None], 3, axis=2)
    wb = np.asarray(c.white_balance, np.float64)
    peak = float(wb.max())
    if not np.all(wb == 1.0):
        out = out * (wb / peak).astype(np.float32)
    return out.round().astype(np.uint8), peak * c.exposure
