"""Composing one camera's frame at one tick, and what that frame truly shows.

Per frame the work is: copy a slice of the belt strip onto the belt canvas, alpha-paste the few
sprites in view, one cv2.multiply for vignetting, white balance and exposure, two saturating adds
for sensor noise, then turn the canvas into the camera image (geometry.to_image) and apply the
style's optional lens and codec effects (motion blur, defocus, gamma, JPEG). Everything else
(sprites, texture, noise patterns) is precomputed so rendering stays well ahead of real time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from daemon.sim.faults import Corruption
from daemon.sim.geometry import NUDGE_MAX_CM, Geometry
from daemon.sim.kinds import Look, rotated
from daemon.sim.layout import Placed, sprite_for
from daemon.sim.sprites import DEFAULT_SHADING, Shading
from daemon.sim.style import DEFAULT, Style
from daemon.sim.surface import BeltStrip, U8Image, shading_map, surroundings
from daemon.sim.worker import Outcome

_NOISE_PATTERNS = 8
_SPIN_STEP = math.radians(5.0)
_WHOLE = 1e-6  # a travel fraction below this is drawn as the whole pixel (no blend)


@dataclass(frozen=True)
class Seen:
    """One object in one frame: its circumscribing circle in image pixels."""

    id: int
    cx: float
    cy: float
    radius: float


class Scene:
    """The belt and what lies on it; shared by both cameras (one physical belt)."""

    def __init__(self, geometry: Geometry, objects: list[Placed], outcomes: dict[int, Outcome],
                 belt: BeltStrip, shading: Shading = DEFAULT_SHADING,
                 max_radius_cm: float = 7.5) -> None:
        self.geometry = geometry
        self.belt = belt
        self.shading = shading
        self.objects = sorted(objects, key=lambda o: o.u_px)
        self.outcomes = outcomes
        self._u = np.array([o.u_px for o in self.objects], dtype=np.float64)
        # Generous reach: the largest sprite half-size (with its shadow) plus the largest nudge.
        self._reach = max(260, round((2 * max_radius_cm + NUDGE_MAX_CM) * geometry.px_per_cm) + 60)

    def in_range(self, travel_px: float, x0: int, x1: int) -> list[Placed]:
        """Objects whose anchor may lie within world x [x0 - reach, x1 + reach) at this travel."""
        lo = np.searchsorted(self._u, travel_px - x1 - self._reach, side="left")
        hi = np.searchsorted(self._u, travel_px - x0 + self._reach, side="right")
        return sorted(self.objects[lo:hi], key=lambda o: o.id)

    def placement(self, o: Placed, travel_px: float) -> tuple[Look, float, int] | None:
        """Look and world anchor (x, y) of an object at this travel; None once it was removed.
        x is sub-pixel (the belt's travel is); y is the object's whole-pixel row."""
        x = travel_px - o.u_px
        if x < self.geometry.worker_px:
            return _spun(o, o.look, x), x, o.y_px
        out = self.outcomes[o.id]
        if out.removed:
            return None
        if out.nudge is None:
            return _spun(o, o.look, x), x, o.y_px
        return _spun(o, out.nudge.look, x), x + out.nudge.dx, o.y_px + out.nudge.dy


def _shifted(premul: NDArray[np.float32], keep: NDArray[np.float32],
             frac: float) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """A sprite moved right by frac (0 < frac < 1) of a pixel, one column wider: column j
    takes 1 - frac of source column j and frac of column j - 1 (the area each covers of it).
    Outside the sprite premul is the paste's rounding +0.5 and keep is 1 (the belt shows)."""
    h, w = keep.shape[:2]
    p = cv2.copyMakeBorder(premul, 0, 0, 1, 1, cv2.BORDER_CONSTANT, value=(0.5, 0.5, 0.5))
    k = cv2.copyMakeBorder(keep.reshape(h, w), 0, 0, 1, 1, cv2.BORDER_CONSTANT, value=1.0)
    a = 1.0 - frac
    ps = cv2.addWeighted(p[:, 1:], a, p[:, :-1], frac, 0.0)
    ks = cv2.addWeighted(k[:, 1:], a, k[:, :-1], frac, 0.0)
    return np.asarray(ps, np.float32), np.asarray(ks, np.float32).reshape(h, w + 1, 1)


def _spun(o: Placed, look: Look, x: float) -> Look:
    """A rolling object's look at world x; the angle is quantised so a few sprites serve a pass."""
    if o.spin == 0.0:
        return look
    return rotated(look, round(o.spin * x / _SPIN_STEP) * _SPIN_STEP)


class CameraRenderer:
    def __init__(self, camera: str, scene: Scene, rng: np.random.Generator,
                 style: Style = DEFAULT, truth_edges: bool = False) -> None:
        g = scene.geometry
        self.camera = camera
        self.scene = scene
        self.style = style
        # False: truth lists an object only while its centre is in the image (the original);
        # True: while any of its body is (docs/contracts.md; what outside renderers write).
        self.truth_edges = truth_edges
        self._offset = g.view_offset_px(camera)
        self._work = surroundings(g, rng, style.surroundings)
        self._shade, self._gain = shading_map(g, rng, style.camera,
                                              style.surroundings.rail_edge_shadow)
        self._out = np.empty_like(self._work)
        shape = (_NOISE_PATTERNS, g.across_px, g.along_px, 3)
        noise = np.round(rng.standard_normal(shape, dtype=np.float32)
                         * np.float32(style.camera.noise_sigma))
        self._noise_up = np.clip(noise, 0, 255).astype(np.uint8)
        self._noise_down = np.clip(-noise, 0, 255).astype(np.uint8)
        cam = style.camera
        self._lut = None
        if cam.gamma != 1.0:
            levels = np.arange(256, dtype=np.float64) / 255.0
            self._lut = np.round(255.0 * levels ** (1.0 / cam.gamma)).astype(np.uint8)
        self._rng = rng

    def render(self, travel_px: float, gain: float,
               step_px: float = 0.0) -> tuple[U8Image, list[Seen]]:
        """The image at this belt travel (px, sub-pixel); step_px is the travel since the
        previous tick (for motion blur).

        A sensor pixel integrates the light over its area, so whatever lies a fraction of a pixel
        off the grid shows in its edge pixels' levels. Belt and sprites are drawn that way: each
        output pixel is the area-weighted mix of the two source pixels it straddles along travel
        (the exact box integral of a piecewise-constant image shifted by the fraction). At a
        whole-pixel travel this is the plain copy."""
        g = self.scene.geometry
        band = self._work[g.belt_y0 : g.belt_y1]
        # The belt column under canvas column x is x + offset - travel (see layout's convention).
        c = self._offset - travel_px
        c0 = math.floor(c)
        frac = c - c0
        if frac < _WHOLE:
            band[:] = self.scene.belt.window(c0)
        else:
            win = self.scene.belt.window(c0, spare_columns=1)
            cv2.addWeighted(win[:, :-1], 1.0 - frac, win[:, 1:], frac, 0.0, dst=band)
        seen: list[Seen] = []
        for o in self.scene.in_range(travel_px, self._offset, self._offset + g.along_px):
            where = self.scene.placement(o, travel_px)
            if where is None:
                continue
            look, wx, wy = where
            sprite = sprite_for(look, g.px_per_cm, self.scene.shading)
            ax, ay = wx - self._offset, wy
            left, y0 = ax - sprite.anchor[0], ay - sprite.anchor[1]
            x0 = math.floor(left)
            if -sprite.keep.shape[1] - 1 < x0 < g.along_px:  # any of it in view
                premul, keep = sprite.premul, sprite.keep
                if left - x0 >= _WHOLE:
                    premul, keep = _shifted(premul, keep, left - x0)
                self._paste(premul, keep, x0, y0)
            cx, cy = left + sprite.centre[0], y0 + sprite.centre[1]
            if 0 <= cx < g.along_px and 0 <= cy < g.across_px or (
                    self.truth_edges and self._body_in_view(sprite.mask, x0, y0)):
                ix, iy = g.point_to_image(cx, cy)
                seen.append(Seen(o.id, ix, iy, sprite.radius))
        cv2.multiply(self._work, self._shade, dst=self._out, scale=gain * self._gain / 255.0)
        cam = self.style.camera
        if cam.motion_blur > 0.0 and step_px > 0.0:
            # The shutter stays open while the belt moves: objects and belt smear along travel
            # (symmetrically, so the truth centre stays the blurred object's centre).
            length = int(round(cam.motion_blur * step_px))
            if length >= 2:
                out_band = self._out[g.belt_y0 : g.belt_y1]
                out_band[:] = cv2.blur(out_band, (length, 1))
        k = int(self._rng.integers(0, _NOISE_PATTERNS))
        cv2.add(self._out, self._noise_up[k], dst=self._out)
        cv2.subtract(self._out, self._noise_down[k], dst=self._out)
        image = g.to_image(self._out)
        if cam.defocus > 0.0:
            image = np.asarray(cv2.GaussianBlur(image, (0, 0), cam.defocus))
        if self._lut is not None:
            image = np.asarray(cv2.LUT(image, self._lut))
        if cam.jpeg_quality > 0:
            ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, cam.jpeg_quality])
            if ok:
                image = np.asarray(cv2.imdecode(buf, cv2.IMREAD_COLOR))
        return image, seen

    def _body_in_view(self, mask: NDArray[np.bool_], x0: int, y0: int) -> bool:
        g = self.scene.geometry
        h, w = mask.shape
        xa, ya = max(x0, 0), max(y0, 0)
        xb, yb = min(x0 + w, g.along_px), min(y0 + h, g.across_px)
        return xa < xb and ya < yb and bool(mask[ya - y0 : yb - y0, xa - x0 : xb - x0].any())

    def _paste(self, premul: NDArray[np.float32], keep: NDArray[np.float32], x0: int,
               y0: int) -> None:
        g = self.scene.geometry
        h, w = keep.shape[:2]
        # Clip to the belt band: sprites never draw on the static rails, which are not redrawn.
        xa, ya = max(x0, 0), max(y0, g.belt_y0)
        xb, yb = min(x0 + w, g.along_px), min(y0 + h, g.belt_y1)
        if xa >= xb or ya >= yb:
            return
        dst = self._work[ya:yb, xa:xb]
        sx, sy = xa - x0, ya - y0
        blended = dst * keep[sy : sy + yb - ya, sx : sx + xb - xa]
        blended += premul[sy : sy + yb - ya, sx : sx + xb - xa]
        dst[:] = blended.astype(np.uint8)

    def corrupt(self, frame: U8Image, c: Corruption) -> U8Image:
        """What a broken capture looks like: black, random bytes, or a half-decoded grey tail."""
        if c.kind == "black":
            return np.zeros_like(frame)
        if c.kind == "noise":
            return self._rng.integers(0, 256, frame.shape, dtype=np.uint8)
        out = frame.copy()
        out[c.valid_rows :] = 128
        return out
