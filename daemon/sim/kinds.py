"""The seven produce-like kinds (after Fig. 8 of the paper), five more shapes, and their
per-instance variation.

Kinds 1..7 are the paper's and the only ones the default style draws. Kinds 8..12 widen the range
of shapes for other styles: long and tapered (carrot), flat and irregular (leaf), irregular and
lobed (ginger), large and uniform white (part: a moulded part or a peeled root; the case that a
background model absorbs), long and straight (courgette).

Each kind is an outline plus a flat albedo, both written in the object's own (u, v) frame, so the
same instance can be redrawn at another angle (a worker's nudge) with identical texture and shape.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from daemon.sim.blemish import Marks, dress
from daemon.sim.bruise import Bruise, bruise_cover
from daemon.sim.sprites import (
    DEFAULT_SHADING,
    Finish,
    FloatImage,
    Shading,
    Sprite,
    canvas_margin,
    finish_sprite,
    polygon_mask,
    smooth_noise,
)

KIND_NAMES: dict[int, str] = {
    1: "tomato",
    2: "orange",
    3: "banana",
    4: "cucumber",
    5: "plum",
    6: "potato",
    7: "pepper",
    8: "carrot",
    9: "leaf",
    10: "ginger",
    11: "part",
    12: "courgette",
}
PAPER_KINDS: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7)
# Largest circumscribing radius (cm) of each kind at scale 1.0 over 200 instances (make_shape at
# 4 px/cm, which adds ~0.1 cm); what geometry needs to keep the worker out of the cameras' sight.
MAX_RADIUS_CM: dict[int, float] = {1: 3.7, 2: 4.3, 3: 5.6, 4: 5.3, 5: 2.7, 6: 4.2, 7: 4.2,
                                   8: 7.2, 9: 6.8, 10: 6.1, 11: 6.2, 12: 6.9}


@dataclass(frozen=True)
class Look:
    """Everything that makes one instance unique; `make_sprite(look)` is a pure function of it."""

    kind: int
    scale: float  # size relative to the kind's nominal size
    angle: float  # radians, orientation of the object's long axis in the image
    tint: tuple[float, float, float]  # per-channel colour multipliers
    seed: int  # shape wobble and texture noise
    bruise: Bruise | None = None  # the bruise task's defect; never on a body's shape
    marks: Marks | None = None  # the subtle task's harmless marks (daemon/sim/blemish.py)


def random_look(kind: int, rng: np.random.Generator,
                scale: tuple[float, float] = (0.9, 1.1)) -> Look:
    tint = rng.normal(1.0, 0.05, 3) * rng.uniform(0.92, 1.08)
    return Look(
        kind=kind,
        scale=float(rng.uniform(*scale)),
        angle=float(rng.uniform(0.0, 2.0 * math.pi)),
        tint=(float(tint[0]), float(tint[1]), float(tint[2])),
        seed=int(rng.integers(0, 2**31 - 1)),
    )


def rotated(look: Look, delta: float) -> Look:
    return replace(look, angle=look.angle + delta)


@dataclass(frozen=True)
class _Frame:
    """Per-pixel coordinates of the drawing canvas in the object's own frame."""

    u: FloatImage  # along the object's long axis, px
    v: FloatImage  # across it, px
    size: int

    @property
    def rho(self) -> FloatImage:
        return np.hypot(self.u, self.v)

    @property
    def theta(self) -> FloatImage:
        return np.arctan2(self.v, self.u)


# An outline is in object coordinates (px); the albedo function sees the canvas frame and the
# object mask and returns BGR 0..255.
_Shape = tuple[NDArray[np.float64], Callable[[_Frame, FloatImage], FloatImage], Finish]


@dataclass(frozen=True)
class Shape:
    """An instance's body only (no texture): what layout needs to space and touch objects."""

    mask: NDArray[np.bool_]
    anchor: tuple[int, int]  # canvas centre, in this crop's pixels
    centre: tuple[float, float]  # circumscribing circle centre, this crop's pixels
    radius: float


def _draw(look: Look, px_per_cm: float,
          shading: Shading = DEFAULT_SHADING) -> tuple[_Frame, FloatImage, _Shape]:
    rng = np.random.default_rng(look.seed)
    shape = _BUILDERS[look.kind](rng, look.scale * px_per_cm)
    outline = shape[0]
    extent = float(np.hypot(outline[:, 0], outline[:, 1]).max())
    size = 2 * (int(math.ceil(extent)) + canvas_margin(extent, shading)) + 1
    c = size // 2
    cos_a, sin_a = math.cos(look.angle), math.sin(look.angle)
    xs = np.arange(size, dtype=np.float32) - c
    gx, gy = np.meshgrid(xs, xs)
    frame = _Frame(u=cos_a * gx + sin_a * gy, v=-sin_a * gx + cos_a * gy, size=size)
    px = c + cos_a * outline[:, 0] - sin_a * outline[:, 1]
    py = c + sin_a * outline[:, 0] + cos_a * outline[:, 1]
    return frame, polygon_mask(np.column_stack([px, py]), size), shape


def make_shape(look: Look, px_per_cm: float) -> Shape:
    frame, mask, _ = _draw(look, px_per_cm)
    solid = mask > 0.5
    ys, xs = np.nonzero(solid)
    y0, x0 = int(ys.min()), int(xs.min())
    c = frame.size // 2
    pts = np.column_stack([xs, ys]).astype(np.float32)
    (ccx, ccy), radius = cv2.minEnclosingCircle(pts)
    return Shape(
        mask=np.ascontiguousarray(solid[y0 : ys.max() + 1, x0 : xs.max() + 1]),
        anchor=(c - x0, c - y0),
        centre=(float(ccx) - x0, float(ccy) - y0),
        radius=float(radius) + 0.5,  # pixel centres to pixel edges
    )


def make_sprite(look: Look, px_per_cm: float, shading: Shading = DEFAULT_SHADING) -> Sprite:
    frame, mask, (outline, albedo_fn, finish) = _draw(look, px_per_cm, shading)
    albedo = albedo_fn(frame, mask) * np.asarray(look.tint, np.float32)
    albedo = np.clip(albedo, 0, 255).astype(np.float32)
    if look.bruise is None and look.marks is None:
        return finish_sprite(mask, albedo, finish, shading=shading)
    # Bruised skin is matte: the highlight mostly goes where the bruise is.
    albedo, gloss = dress(albedo, look.bruise, look.marks, outline, mask, frame.u, frame.v)
    return finish_sprite(mask, albedo, finish, gloss_map=gloss, shading=shading)


def bruise_map(look: Look, px_per_cm: float) -> tuple[FloatImage, FloatImage]:
    """(bruise coverage, body mask) on the drawing canvas; coverage is all 0 without a bruise."""
    frame, mask, (outline, _, _) = _draw(look, px_per_cm)
    if look.bruise is None or look.bruise.hidden:
        return np.zeros_like(mask), mask
    return bruise_cover(look.bruise, outline, mask, frame.u, frame.v)[0], mask


def _colour(bgr: tuple[float, float, float], size: int) -> FloatImage:
    return np.broadcast_to(np.asarray(bgr, np.float32), (size, size, 3)).copy()


def _blend(img: FloatImage, where: NDArray[Any], bgr: tuple[float, float, float]) -> FloatImage:
    w = np.clip(where, 0.0, 1.0)[..., None]
    return img * (1.0 - w) + np.asarray(bgr, np.float32) * w


def _radial(
    r_of_theta: Callable[[NDArray[np.float64]], NDArray[np.float64]],
) -> NDArray[np.float64]:
    theta = np.linspace(0.0, 2.0 * math.pi, 120, endpoint=False)
    r = r_of_theta(theta)
    return np.column_stack([r * np.cos(theta), r * np.sin(theta)])


def _ellipse_r(a: float, b: float, theta: NDArray[np.float64]) -> NDArray[np.float64]:
    return a * b / np.sqrt((b * np.cos(theta)) ** 2 + (a * np.sin(theta)) ** 2)


@dataclass(frozen=True)
class _Tube:
    """A bent tube (banana, cucumber): a centreline with a width profile."""

    points: NDArray[np.float64]  # centreline samples, object px
    half_width: NDArray[np.float64]

    def outline(self) -> NDArray[np.float64]:
        tangent = np.gradient(self.points, axis=0)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        left = self.points + normal * self.half_width[:, None]
        right = self.points - normal * self.half_width[:, None]
        return np.vstack([left, right[::-1]])

    def coords(self, f: _Frame, mask: FloatImage) -> tuple[FloatImage, FloatImage]:
        """Each body pixel's position along the tube (0..1) and across it (-1..1 of local width).

        Only pixels under the mask are computed (a nearest-centreline search is the costly part);
        elsewhere both are 0, which the albedo never shows.
        """
        pos = np.zeros(mask.shape, np.float32)
        across = np.zeros(mask.shape, np.float32)
        inside = mask > 0
        pts = self.points.astype(np.float32)
        du = f.u[inside][:, None] - pts[:, 0]
        dv = f.v[inside][:, None] - pts[:, 1]
        nearest = np.argmin(du * du + dv * dv, axis=1)
        rows = np.arange(len(nearest))
        du_n, dv_n = du[rows, nearest], dv[rows, nearest]
        tangent = np.gradient(pts, axis=0)
        cross = tangent[nearest, 0] * dv_n - tangent[nearest, 1] * du_n
        dist = np.hypot(du_n, dv_n)
        pos[inside] = nearest / (len(pts) - 1)
        across[inside] = np.sign(cross) * dist / np.maximum(self.half_width[nearest], 1.0)
        return pos, across


def _tube(length: float, width: float, bend: float, profile: NDArray[np.float64]) -> _Tube:
    s = np.linspace(0.0, 1.0, len(profile))
    u = (s - 0.5) * length
    v = bend * length * (1.0 - (2.0 * s - 1.0) ** 2)
    pts = np.column_stack([u, v - bend * length * 2.0 / 3.0])  # centre the bow on the origin
    return _Tube(points=pts, half_width=profile * width)


def _tomato(rng: np.random.Generator, unit: float) -> _Shape:
    r = 3.25 * unit
    p1, p2 = rng.uniform(0, 2 * math.pi, 2)
    noise_seed = int(rng.integers(0, 2**31 - 1))
    stem = rng.uniform(-0.1, 0.1, 2) * r

    def outline_r(t: NDArray[np.float64]) -> NDArray[np.float64]:
        return r * (1 + 0.03 * np.cos(5 * t + p1) + 0.015 * np.cos(3 * t + p2))

    def albedo(f: _Frame, mask: FloatImage) -> FloatImage:
        nrng = np.random.default_rng(noise_seed)
        img = _colour((38, 42, 196), f.size)
        img *= (1 + 0.05 * smooth_noise(nrng, (f.size, f.size), r / 4))[..., None]
        img *= (1 + 0.025 * smooth_noise(nrng, (f.size, f.size), 0.7))[..., None]
        su, sv = f.u - stem[0], f.v - stem[1]
        rho, th = np.hypot(su, sv), np.arctan2(sv, su)
        img = _blend(img, 0.5 * np.exp(-((rho / (0.45 * r)) ** 2)), (40, 110, 200))  # shoulder
        star = 0.22 * r * (0.45 + 0.55 * np.abs(np.cos(2.5 * th)))
        return _blend(img, np.clip(star - rho + 0.5, 0, 1), (36, 96, 46))

    return _radial(outline_r), albedo, Finish(ambient=0.5, gloss=0.45, shininess=35)


def _orange(rng: np.random.Generator, unit: float) -> _Shape:
    r = 3.9 * unit
    p1 = rng.uniform(0, 2 * math.pi)
    noise_seed = int(rng.integers(0, 2**31 - 1))
    navel = rng.uniform(-0.25, 0.25, 2) * r

    def albedo(f: _Frame, mask: FloatImage) -> FloatImage:
        nrng = np.random.default_rng(noise_seed)
        img = _colour((22, 132, 240), f.size)
        pores = smooth_noise(nrng, (f.size, f.size), 0.9)
        img *= (1 + 0.06 * pores - 0.12 * (pores > 1.8))[..., None]
        img *= (1 + 0.04 * smooth_noise(nrng, (f.size, f.size), r / 3))[..., None]
        rho = np.hypot(f.u - navel[0], f.v - navel[1])
        return _blend(img, np.clip(0.09 * r - rho + 0.5, 0, 1) * 0.7, (30, 80, 150))

    return (_radial(lambda t: r * (1 + 0.015 * np.cos(2 * t + p1))), albedo,
            Finish(ambient=0.5, gloss=0.15, shininess=12))


def _banana(rng: np.random.Generator, unit: float) -> _Shape:
    s = np.linspace(0.0, 1.0, 64)
    profile = np.maximum(0.28, np.sin(np.pi * np.clip(s * 1.06 - 0.02, 0, 1)) ** 0.55)
    tube = _tube(10.0 * unit, 1.45 * unit, float(rng.uniform(0.13, 0.19)), profile)
    noise_seed = int(rng.integers(0, 2**31 - 1))
    ripeness = float(rng.uniform(0.0, 0.6))

    def albedo(f: _Frame, mask: FloatImage) -> FloatImage:
        nrng = np.random.default_rng(noise_seed)
        pos, across = tube.coords(f, mask)
        img = _colour((42, 204, 234), f.size)
        img = _blend(img, (1 - pos / 0.3) * (1 - ripeness), (60, 192, 170))  # green stem end
        ridge = np.exp(-(((np.abs(across) - 0.45) / 0.08) ** 2))
        img *= (1 - 0.12 * ridge)[..., None]
        spots = smooth_noise(nrng, (f.size, f.size), 1.0) > 2.4 - ripeness
        img = _blend(img, spots * 0.6, (32, 70, 110))
        img = _blend(img, (pos < 0.07).astype(np.float32), (40, 70, 90))  # stem
        return _blend(img, (pos > 0.975).astype(np.float32), (30, 34, 40))  # blossom tip

    return tube.outline(), albedo, Finish(ambient=0.55, gloss=0.1, shininess=10, height=0.7)


def _cucumber(rng: np.random.Generator, unit: float) -> _Shape:
    s = np.linspace(0.0, 1.0, 64)
    profile = np.sin(np.pi * np.clip(s * 1.02 - 0.01, 0.0, 1.0)) ** 0.3
    tube = _tube(10.0 * unit, 1.15 * unit, float(rng.uniform(0.0, 0.06)), profile)
    noise_seed = int(rng.integers(0, 2**31 - 1))
    phase = float(rng.uniform(0, 2 * math.pi))

    def albedo(f: _Frame, mask: FloatImage) -> FloatImage:
        nrng = np.random.default_rng(noise_seed)
        pos, across = tube.coords(f, mask)
        img = _colour((30, 82, 30), f.size)
        wobble = 0.6 * smooth_noise(nrng, (f.size, f.size), 4.0)
        stripes = 0.5 + 0.5 * np.cos(across * 3.2 * math.pi + phase + wobble)
        img = _blend(img, 0.35 * stripes**3, (70, 150, 110))
        warts = smooth_noise(nrng, (f.size, f.size), 0.8) > 2.3
        img = _blend(img, warts * 0.5, (120, 190, 170))
        return _blend(img, (pos > 0.97) * 0.6, (60, 150, 160))

    return tube.outline(), albedo, Finish(ambient=0.55, gloss=0.25, shininess=25, height=0.6)


def _plum(rng: np.random.Generator, unit: float) -> _Shape:
    a = 2.35 * unit
    b = a * float(rng.uniform(0.84, 0.92))
    noise_seed = int(rng.integers(0, 2**31 - 1))

    def albedo(f: _Frame, mask: FloatImage) -> FloatImage:
        nrng = np.random.default_rng(noise_seed)
        img = _colour((72, 24, 64), f.size)
        bloom = np.clip(0.5 + 0.5 * smooth_noise(nrng, (f.size, f.size), a / 3), 0, 1)
        img += (np.array([30, 22, 24], np.float32) * bloom[..., None] * 0.7)
        suture = np.abs(f.v - 0.12 * b * np.sin(f.u / a * 1.3))
        return img * (1 - 0.3 * np.exp(-((suture / 1.3) ** 2)) * (np.abs(f.u) < 0.9 * a))[..., None]

    return (_radial(lambda t: _ellipse_r(a, b, t)), albedo,
            Finish(ambient=0.5, gloss=0.22, shininess=15, height=0.9))


def _potato(rng: np.random.Generator, unit: float) -> _Shape:
    a = 3.5 * unit
    b = a / float(rng.uniform(1.2, 1.5))
    harmonics = [(k, float(rng.normal(0, 0.055 / math.sqrt(k - 1))), float(rng.uniform(0, 6.3)))
                 for k in range(2, 6)]
    noise_seed = int(rng.integers(0, 2**31 - 1))
    n_eyes = int(rng.integers(5, 10))
    eyes = [(rng.uniform(-0.75, 0.75) * a, rng.uniform(-0.7, 0.7) * b, rng.uniform(1.3, 2.8))
            for _ in range(n_eyes)]

    def outline_r(t: NDArray[np.float64]) -> NDArray[np.float64]:
        wobble = sum(amp * np.cos(k * t + ph) for k, amp, ph in harmonics)
        return _ellipse_r(a, b, t) * (1 + wobble)

    def albedo(f: _Frame, mask: FloatImage) -> FloatImage:
        nrng = np.random.default_rng(noise_seed)
        img = _colour((78, 126, 160), f.size)
        img *= (1 + 0.09 * smooth_noise(nrng, (f.size, f.size), a / 5))[..., None]
        img *= (1 + 0.05 * smooth_noise(nrng, (f.size, f.size), 0.8))[..., None]
        dirt = np.clip(smooth_noise(nrng, (f.size, f.size), a / 4) - 0.8, 0, 1)
        img = _blend(img, dirt * 0.5, (50, 75, 95))
        for eu, ev, er in eyes:
            d = np.hypot(f.u - eu, f.v - ev)
            img *= (1 - 0.4 * np.clip(er - d + 0.5, 0, 1))[..., None]
        return img

    return _radial(outline_r), albedo, Finish(ambient=0.6, gloss=0.03, shininess=6, height=0.8)


def _pepper(rng: np.random.Generator, unit: float) -> _Shape:
    r = 3.6 * unit
    lobes = int(rng.integers(3, 5))
    p1, p2 = (float(x) for x in rng.uniform(0, 2 * math.pi, 2))
    noise_seed = int(rng.integers(0, 2**31 - 1))

    def outline_r(t: NDArray[np.float64]) -> NDArray[np.float64]:
        return r * (1 + 0.065 * np.cos(lobes * t + p1) + 0.02 * np.cos(2 * t + p2))

    def albedo(f: _Frame, mask: FloatImage) -> FloatImage:
        nrng = np.random.default_rng(noise_seed)
        img = _colour((38, 192, 64), f.size)
        img *= (1 + 0.04 * smooth_noise(nrng, (f.size, f.size), r / 4))[..., None]
        crease = np.clip(-np.cos(lobes * f.theta + p1), 0, 1) ** 6 * np.clip(f.rho / r, 0, 1)
        img *= (1 - 0.3 * crease)[..., None]
        rho = f.rho
        img *= (1 - 0.35 * np.exp(-(((rho - 0.2 * r) / (0.07 * r)) ** 2)))[..., None]
        return _blend(img, np.clip(0.12 * r - rho + 0.5, 0, 1), (50, 110, 80))  # stem

    return _radial(outline_r), albedo, Finish(ambient=0.45, gloss=0.6, shininess=40, height=1.1)


def _carrot(rng: np.random.Generator, unit: float) -> _Shape:
    s = np.linspace(0.0, 1.0, 64)
    # Thick at the crown, tapering to a point: long and thin, a little bent.
    profile = np.clip(1.0 - s, 0.06, 1.0) ** 0.8 * np.clip(s * 12.0, 0.0, 1.0) ** 0.3
    profile = np.maximum(profile, 0.08)
    length = 12.0 * unit * float(rng.uniform(0.85, 1.15))
    tube = _tube(length, 1.3 * unit, float(rng.uniform(0.0, 0.08)), profile)
    noise_seed = int(rng.integers(0, 2**31 - 1))

    def albedo(f: _Frame, mask: FloatImage) -> FloatImage:
        nrng = np.random.default_rng(noise_seed)
        pos, across = tube.coords(f, mask)
        img = _colour((30, 110, 230), f.size)
        rings = smooth_noise(nrng, (f.size, f.size), 0.8)
        img *= (1 - 0.1 * (np.abs(np.sin(pos * 60.0 + rings)) > 0.93))[..., None]
        img *= (1 + 0.05 * smooth_noise(nrng, (f.size, f.size), unit))[..., None]
        return _blend(img, (pos < 0.04).astype(np.float32), (40, 90, 60))  # crown

    return tube.outline(), albedo, Finish(ambient=0.55, gloss=0.12, shininess=12, height=0.6)


def _leaf(rng: np.random.Generator, unit: float) -> _Shape:
    a = 5.0 * unit * float(rng.uniform(0.8, 1.2))
    b = a * float(rng.uniform(0.45, 0.7))
    harmonics = [(k, float(rng.normal(0, 0.08 / k ** 0.5)), float(rng.uniform(0, 6.3)))
                 for k in range(3, 12)]
    noise_seed = int(rng.integers(0, 2**31 - 1))

    def outline_r(t: NDArray[np.float64]) -> NDArray[np.float64]:
        wobble = sum(amp * np.cos(k * t + ph) for k, amp, ph in harmonics)
        return _ellipse_r(a, b, t) * (1 + wobble)

    def albedo(f: _Frame, mask: FloatImage) -> FloatImage:
        nrng = np.random.default_rng(noise_seed)
        img = _colour((50, 150, 70), f.size)
        img *= (1 + 0.1 * smooth_noise(nrng, (f.size, f.size), a / 4))[..., None]
        midrib = np.exp(-((f.v / (0.04 * a)) ** 2)) * (np.abs(f.u) < 0.95 * a)
        veins = np.exp(-((np.sin((f.u - 0.6 * np.abs(f.v)) / (0.12 * a) * math.pi) / 0.15) ** 2))
        img = _blend(img, 0.6 * midrib, (150, 210, 190))
        return _blend(img, 0.25 * veins, (110, 190, 150))

    # Flat: barely any relief and a short shadow.
    return _radial(outline_r), albedo, Finish(ambient=0.7, gloss=0.15, shininess=20, height=0.2)


def _ginger(rng: np.random.Generator, unit: float) -> _Shape:
    # A few knobbly lobes fused into one irregular body.
    n = int(rng.integers(3, 6))
    lobes = [(0.0, 0.0, 2.2 * unit)]
    for _ in range(n - 1):
        px_, py_, pr = lobes[int(rng.integers(0, len(lobes)))]
        phi = rng.uniform(0, 2 * math.pi)
        lr_new = float(rng.uniform(1.1, 1.8)) * unit
        d = (pr + lr_new) * 0.7
        lobes.append((px_ + d * math.cos(phi), py_ + d * math.sin(phi), lr_new))
    mx = float(np.mean([lx for lx, _, _ in lobes]))
    my = float(np.mean([ly for _, ly, _ in lobes]))
    lobes = [(lx - mx, ly - my, lr) for lx, ly, lr in lobes]
    theta = np.linspace(0.0, 2.0 * math.pi, 180, endpoint=False)
    # Outline: the farthest lobe edge in each direction (a star-shaped union of discs).
    r = np.zeros_like(theta)
    for lx, ly, lr in lobes:
        proj = lx * np.cos(theta) + ly * np.sin(theta)
        perp2 = (lx**2 + ly**2) - proj**2
        reach = proj + np.sqrt(np.clip(lr**2 - perp2, 0.0, None))
        r = np.maximum(r, np.where(lr**2 >= perp2, reach, 0.0))
    r = np.maximum(r, 0.8 * unit)
    r = np.convolve(np.concatenate([r[-3:], r, r[:3]]), np.ones(7) / 7, mode="valid")
    noise_seed = int(rng.integers(0, 2**31 - 1))

    def albedo(f: _Frame, mask: FloatImage) -> FloatImage:
        nrng = np.random.default_rng(noise_seed)
        img = _colour((120, 170, 200), f.size)
        img *= (1 + 0.08 * smooth_noise(nrng, (f.size, f.size), unit))[..., None]
        rings = np.abs(np.sin(f.u / (0.5 * unit) + smooth_noise(nrng, (f.size, f.size), 2.0)))
        return img * (1 - 0.12 * (rings < 0.12))[..., None]

    return (np.column_stack([r * np.cos(theta), r * np.sin(theta)]), albedo,
            Finish(ambient=0.6, gloss=0.05, shininess=8, height=0.8))


def _part(rng: np.random.Generator, unit: float) -> _Shape:
    # A large uniform white body: a rounded rectangle or a disc, 8-12 cm across, matte.
    if rng.random() < 0.5:
        a = 5.0 * unit * float(rng.uniform(0.9, 1.1))
        b = a * float(rng.uniform(0.55, 0.8))
        n = float(rng.uniform(3.0, 5.0))  # superellipse exponent: rounded corners

        def outline_r(t: NDArray[np.float64]) -> NDArray[np.float64]:
            c, s = np.abs(np.cos(t)), np.abs(np.sin(t))
            return 1.0 / ((c / a) ** n + (s / b) ** n) ** (1.0 / n)
    else:
        rr = 4.2 * unit * float(rng.uniform(0.9, 1.1))

        def outline_r(t: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.full_like(t, rr)
    white = float(rng.uniform(215, 240))

    def albedo(f: _Frame, mask: FloatImage) -> FloatImage:
        return _colour((white * 0.98, white, white * 0.99), f.size)

    return _radial(outline_r), albedo, Finish(ambient=0.7, gloss=0.05, shininess=8, height=0.5)


def _courgette(rng: np.random.Generator, unit: float) -> _Shape:
    s = np.linspace(0.0, 1.0, 64)
    profile = np.sin(np.pi * np.clip(s * 1.02 - 0.01, 0.0, 1.0)) ** 0.25 * (0.85 + 0.15 * s)
    tube = _tube(12.0 * unit * float(rng.uniform(0.85, 1.1)), 1.6 * unit,
                 float(rng.uniform(0.0, 0.04)), profile)
    noise_seed = int(rng.integers(0, 2**31 - 1))

    def albedo(f: _Frame, mask: FloatImage) -> FloatImage:
        nrng = np.random.default_rng(noise_seed)
        pos, across = tube.coords(f, mask)
        img = _colour((40, 110, 50), f.size)
        speckle = smooth_noise(nrng, (f.size, f.size), 1.2) > 1.5
        img = _blend(img, speckle * 0.4, (90, 170, 140))
        return _blend(img, (pos < 0.03).astype(np.float32), (60, 120, 140))

    return tube.outline(), albedo, Finish(ambient=0.55, gloss=0.35, shininess=30, height=0.6)


_BUILDERS: dict[int, Callable[[np.random.Generator, float], _Shape]] = {
    1: _tomato,
    2: _orange,
    3: _banana,
    4: _cucumber,
    5: _plum,
    6: _potato,
    7: _pepper,
    8: _carrot,
    9: _leaf,
    10: _ginger,
    11: _part,
    12: _courgette,
}
