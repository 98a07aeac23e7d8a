"""Composing one camera's frame at one tick, and what that frame truly shows.

Per frame the work is: copy a slice of the belt strip, alpha-paste the few sprites in view, one
cv2.multiply for vignetting and exposure, two saturating adds for sensor noise. Everything else
(sprites, texture, noise patterns) is precomputed so rendering stays well ahead of real time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from daemon.sim.faults import Corruption
from daemon.sim.geometry import Geometry
from daemon.sim.kinds import Look, rotated
from daemon.sim.layout import Placed, sprite_for
from daemon.sim.surface import BeltStrip, U8Image, shading_map, surroundings
from daemon.sim.worker import Outcome

_NOISE_PATTERNS = 8
_NOISE_SIGMA = 2.0
_SPIN_STEP = math.radians(5.0)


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
                 belt: BeltStrip) -> None:
        self.geometry = geometry
        self.belt = belt
        self.objects = sorted(objects, key=lambda o: o.u_px)
        self.outcomes = outcomes
        self._u = np.array([o.u_px for o in self.objects], dtype=np.int64)
        # Generous reach: the largest sprite half-size plus the largest nudge.
        self._reach = 260

    def in_range(self, travel_px: int, x0: int, x1: int) -> list[Placed]:
        """Objects whose anchor may lie within world x [x0 - reach, x1 + reach) at this travel."""
        lo = np.searchsorted(self._u, travel_px - x1 - self._reach, side="left")
        hi = np.searchsorted(self._u, travel_px - x0 + self._reach, side="right")
        return sorted(self.objects[lo:hi], key=lambda o: o.id)

    def placement(self, o: Placed, travel_px: int) -> tuple[Look, int, int] | None:
        """Look and world anchor (x, y) of an object at this travel; None once it was removed."""
        x = travel_px - o.u_px
        if x < self.geometry.worker_px:
            return _spun(o, o.look, x), x, o.y_px
        out = self.outcomes[o.id]
        if out.removed:
            return None
        if out.nudge is None:
            return _spun(o, o.look, x), x, o.y_px
        return _spun(o, out.nudge.look, x), x + out.nudge.dx, o.y_px + out.nudge.dy


def _spun(o: Placed, look: Look, x: int) -> Look:
    """A rolling object's look at world x; the angle is quantised so a few sprites serve a pass."""
    if o.spin == 0.0:
        return look
    return rotated(look, round(o.spin * x / _SPIN_STEP) * _SPIN_STEP)


class CameraRenderer:
    def __init__(self, camera: str, scene: Scene, rng: np.random.Generator) -> None:
        g = scene.geometry
        self.camera = camera
        self.scene = scene
        self._offset = g.view_offset_px(camera)
        self._work = surroundings(g, rng)
        self._shade = shading_map(g, rng)
        self._out = np.empty_like(self._work)
        shape = (_NOISE_PATTERNS, g.height, g.width, 3)
        noise = np.round(rng.standard_normal(shape, dtype=np.float32) * _NOISE_SIGMA)
        self._noise_up = np.clip(noise, 0, 255).astype(np.uint8)
        self._noise_down = np.clip(-noise, 0, 255).astype(np.uint8)
        self._rng = rng

    def render(self, travel_px: int, gain: float) -> tuple[U8Image, list[Seen]]:
        g = self.scene.geometry
        band = self._work[g.belt_y0 : g.belt_y1]
        # The belt column under image column x is x + offset - travel (see layout's convention).
        band[:] = self.scene.belt.window(self._offset - travel_px)
        seen: list[Seen] = []
        for o in self.scene.in_range(travel_px, self._offset, self._offset + g.width):
            where = self.scene.placement(o, travel_px)
            if where is None:
                continue
            look, wx, wy = where
            sprite = sprite_for(look, g.px_per_cm)
            ax, ay = wx - self._offset, wy
            self._paste(sprite.premul, sprite.keep, ax - sprite.anchor[0], ay - sprite.anchor[1])
            cx = ax - sprite.anchor[0] + sprite.centre[0]
            cy = ay - sprite.anchor[1] + sprite.centre[1]
            if 0 <= cx < g.width and 0 <= cy < g.height:
                seen.append(Seen(o.id, cx, cy, sprite.radius))
        cv2.multiply(self._work, self._shade, dst=self._out, scale=gain / 255.0)
        k = int(self._rng.integers(0, _NOISE_PATTERNS))
        cv2.add(self._out, self._noise_up[k], dst=self._out)
        cv2.subtract(self._out, self._noise_down[k], dst=self._out)
        return self._out, seen

    def _paste(self, premul: NDArray[np.float32], keep: NDArray[np.float32], x0: int,
               y0: int) -> None:
        g = self.scene.geometry
        h, w = keep.shape[:2]
        # Clip to the belt band: sprites never draw on the static rails, which are not redrawn.
        xa, ya = max(x0, 0), max(y0, g.belt_y0)
        xb, yb = min(x0 + w, g.width), min(y0 + h, g.belt_y1)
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
