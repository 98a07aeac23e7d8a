"""The subtle defect task: defects of several looks, harmless marks that are not defects, defects
no camera can see, and a worker who errs more where the job is hard.

`vegbot simulate --task 0 --subtle`. Every kind may carry
- a defect (DEFECT_FRACTION of objects, the target): a bruise of 1-10 % of the visible surface in
  one of bruise.STYLES (brown, purple-grey, pale tan, mottled black rot, speckled russet scab);
  HIDDEN_FRACTION of the defects are on the side facing away from the cameras and drawn nowhere
  (truth says `hidden_defect`): the worker turns the object and sees it, no crop can;
- harmless marks, each independently, on defective and sound objects alike: sugar freckles
  (many dark specks), a price sticker, a stem scar at one end, a smear of earth. The task never
  wants them removed, though some look like a defect at a glance.
The worker misses small defects (< 3 % of the surface) three times as often as others, and
takes sound objects that carry earth or a scar twice as often as clean ones.

Marks live in the object's own (u, v) frame like bruises, so they turn with the object."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from daemon.sim.bruise import STYLES, Bruise, apply_bruise, bruise_cover, mottled

FloatImage = NDArray[np.float32]

DEFECT_FRACTION = 0.27  # a packhouse's reject share, 25-30 %
DEFECT_AREA = (0.01, 0.10)  # of the visible surface, uniform
HIDDEN_FRACTION = 0.03  # of defects: facing away from both cameras
MARK_RATES = {"freckles": 0.2, "sticker": 0.12, "scar": 0.25, "earth": 0.15}
SMALL_DEFECT = 0.03  # below this share of the surface the worker misses three times as often
_STYLE_NAMES = tuple(k for k in STYLES)
_RIM_PX = 2.5  # marks keep this far inside the outline, as bruises do


@dataclass(frozen=True)
class Marks:
    """Harmless marks of one instance; `seed` places and shapes them."""

    seed: int
    freckles: bool = False
    sticker: bool = False
    scar: bool = False
    earth: bool = False

    def names(self) -> list[str]:
        return [k for k in MARK_RATES if getattr(self, k)]


def random_defect(rng: np.random.Generator) -> tuple[Bruise | None, Marks | None]:
    """One object's defect and marks; always draws the same numbers, so objects keep their
    streams whatever each draw decided."""
    defective = rng.random() < DEFECT_FRACTION
    area = float(rng.uniform(*DEFECT_AREA))
    style = _STYLE_NAMES[int(rng.integers(0, len(_STYLE_NAMES)))]
    hidden = bool(rng.random() < HIDDEN_FRACTION)
    seed = int(rng.integers(0, 2**31 - 1))
    has = {k: bool(rng.random() < rate) for k, rate in MARK_RATES.items()}
    marks_seed = int(rng.integers(0, 2**31 - 1))
    bruise = Bruise(seed, area, style, hidden) if defective else None
    marks = Marks(marks_seed, **has) if any(has.values()) else None
    return bruise, marks


def worker_error(bruise: Bruise | None, marks: Marks | None, base: float) -> tuple[float, float]:
    """(P(miss) if a target, P(take) if not) for the subtle task's worker, from the base rate."""
    miss = base * (3.0 if bruise is not None and bruise.area < SMALL_DEFECT else 1.0)
    take = base / 2 * (2.0 if marks is not None and (marks.earth or marks.scar) else 1.0)
    return miss, take


def dress(albedo: FloatImage, bruise: Bruise | None, marks: Marks | None,
          outline: NDArray[np.float64], mask: FloatImage, u: FloatImage, v: FloatImage
          ) -> tuple[FloatImage, FloatImage]:
    """The albedo with its marks and visible defect drawn in, and the gloss left per pixel."""
    gloss = np.ones_like(mask)
    if marks is not None:
        albedo, gloss = _draw_marks(albedo, gloss, marks, outline, mask, u, v)
    if bruise is not None and not bruise.hidden:
        alpha, depth = bruise_cover(bruise, outline, mask, u, v)
        depth = mottled(bruise, depth, u, v)
        albedo = apply_bruise(albedo, alpha, depth, bruise.style)
        gloss = gloss * (1.0 - STYLES[bruise.style].matte * alpha)
    return albedo, gloss.astype(np.float32)


def _inside(outline: NDArray[np.float64], margin: float, rng: np.random.Generator,
            near: tuple[float, float] | None = None, spread: float = 0.0) -> tuple[float, float]:
    """A point (object px) at least `margin` inside the outline: uniform over the body, or
    within `spread` of `near`."""
    poly = outline.astype(np.float32).reshape(-1, 1, 2)
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    best, best_d = (0.0, 0.0), -math.inf
    for _ in range(200):
        if near is None:
            u, v = (float(x) for x in rng.uniform(lo, hi))
        else:
            u, v = near[0] + rng.normal(0, spread), near[1] + rng.normal(0, spread)
        d = cv2.pointPolygonTest(poly, (u, v), True)
        if d >= margin:
            return u, v
        if d > best_d:
            best, best_d = (u, v), d
    return best


def _disc(u: FloatImage, v: FloatImage, cu: float, cv_: float, r: float) -> FloatImage:
    return np.clip(r - np.hypot(u - cu, v - cv_) + 0.5, 0.0, 1.0).astype(np.float32)


def _mix(albedo: FloatImage, a: FloatImage, bgr: NDArray[np.float32]) -> FloatImage:
    return (albedo * (1.0 - a[..., None]) + bgr * a[..., None]).astype(np.float32)


def _draw_marks(albedo: FloatImage, gloss: FloatImage, marks: Marks,
                outline: NDArray[np.float64], mask: FloatImage, u: FloatImage, v: FloatImage
                ) -> tuple[FloatImage, FloatImage]:
    rng = np.random.default_rng(marks.seed)
    inside = mask > 0.5
    skin = albedo[inside].mean(axis=0) if inside.any() else np.full(3, 128.0, np.float32)
    # Each mark draws its numbers whether or not it is present, so marks are independent.
    freckles = [(_inside(outline, _RIM_PX, rng), float(rng.uniform(0.6, 1.3)))
                for _ in range(int(rng.integers(10, 35)))]
    sticker_at = _inside(outline, 7.0, rng)
    sticker = (float(rng.uniform(4.5, 6.5)), float(rng.uniform(3.0, 4.5)),
               float(rng.uniform(0, math.pi)), int(rng.integers(0, 3)))
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    pole = (float(lo[0] + 0.12 * (hi[0] - lo[0])) if rng.random() < 0.5
            else float(hi[0] - 0.12 * (hi[0] - lo[0])), 0.0)
    if hi[0] - lo[0] < 1.6 * (hi[1] - lo[1]):  # round produce: the stem end faces up
        pole = (float(rng.normal(0, 2.0)), float(rng.normal(0, 2.0)))
    scar_at = _inside(outline, 4.0, rng, near=pole, spread=1.0)
    scar_r = float(rng.uniform(1.8, 3.2))
    earth_at = _inside(outline, 4.0, rng)
    earth_r = float(rng.uniform(5.0, 9.0))
    grain = rng.standard_normal(u.shape).astype(np.float32)
    earth_hue = np.asarray(rng.uniform([60, 75, 85], [85, 100, 110]), np.float32)
    if marks.freckles:
        a = np.zeros_like(mask)
        for (cu, cv_), r in freckles:
            a = np.maximum(a, _disc(u, v, cu, cv_, r))
        albedo = _mix(albedo, 0.75 * a * mask, (0.35 * skin).astype(np.float32))
    if marks.earth:
        d = np.hypot(u - earth_at[0], (v - earth_at[1]) * 1.4)
        a = np.clip(1.0 - d / earth_r, 0.0, 1.0) ** 0.7
        a = np.clip(a * (0.7 + 0.5 * cv2.GaussianBlur(grain, (0, 0), 0.8)), 0.0, 0.85)
        albedo = _mix(albedo, (a * mask).astype(np.float32), earth_hue)
        gloss = gloss * (1.0 - 0.9 * a)
    if marks.scar:
        d = np.hypot(u - scar_at[0], v - scar_at[1])
        ring = np.clip(1.0 - np.abs(d - scar_r) / 1.0, 0.0, 1.0)
        core = np.clip(scar_r - 0.8 - d, 0.0, 1.0)
        albedo = _mix(albedo, (0.8 * ring * mask).astype(np.float32),
                      np.asarray([40, 70, 95], np.float32))
        albedo = _mix(albedo, (0.6 * core * mask).astype(np.float32),
                      np.asarray([90, 130, 150], np.float32))
    if marks.sticker:
        ax, ay, tilt, colour = sticker
        du, dv = u - sticker_at[0], v - sticker_at[1]
        a_ = math.cos(tilt) * du + math.sin(tilt) * dv
        b_ = -math.sin(tilt) * du + math.cos(tilt) * dv
        a = np.clip((1.0 - np.hypot(a_ / ax, b_ / ay)) * min(ax, ay) + 0.5, 0.0, 1.0)
        paper = np.asarray([(235, 235, 235), (70, 200, 235), (210, 170, 90)][colour], np.float32)
        albedo = _mix(albedo, (a * mask).astype(np.float32), paper)
        text = a * (np.abs(b_) < 0.8) * (np.abs(a_) < 0.6 * ax)
        albedo = _mix(albedo, (0.8 * text * mask).astype(np.float32),
                      np.asarray([40, 40, 40], np.float32))
        gloss = gloss * (1.0 + 1.5 * a)
    return albedo, gloss


def subtle_objects(objects: list, rng: np.random.Generator) -> list:
    """Defects and marks for the subtle task, drawn after layout from their own stream: the same
    produce arrives in the same places as in any other task."""
    out = []
    for o in objects:
        bruise, marks = random_defect(rng)
        if bruise is None and marks is None:
            out.append(o)
        else:
            out.append(replace(o, look=replace(o.look, bruise=bruise, marks=marks)))
    return out
