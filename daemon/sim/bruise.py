"""The bruise task's defect: one to three dark, soft, irregular patches in an instance's albedo.

A bruise is part of the instance's look, so it is drawn once into the sprite and moves, turns and
is lit with the object, identical in both cameras. Its shape lives in the object's own (u, v)
frame (an analytic field, no image-aligned noise), so a nudged or rolling object turns its bruise
with it. The total covered area is a fixed fraction of the body's visible area: the field is
thresholded where its soft coverage adds up to exactly that fraction.

Colour: the skin goes towards a brown at a set fraction of its own brightness and loses most of
its gloss, so it reads as a bruise on dark or green produce (plum, cucumber, pepper) as on bright.
It stays far from the belt's neutral grey, so background subtraction keeps the bruised skin as
foreground and the object one blob; patches keep off the outline. The detector's split of
touching objects also compares the colours of a blob's pieces: a long object's bruise is spread
along its middle and kept narrower than the body so that no piece becomes mostly bruise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

FloatImage = NDArray[np.float32]

BRUISE_FRACTION = 1.0 / 7.0  # of all objects, in the bruise task: like one kind of seven
AREA_RANGE = (0.03, 0.10)  # bruised fraction of the body's visible area, uniform per object
_EDGE_PX = 3.5  # width of the soft edge ramp
_RIM_PX = 3.0  # bruises keep this far inside the outline
_MAX_SPAN = 0.45  # a patch's radius at most this fraction of the body's inscribed radius
_BODY_SPAN = 0.6  # on long produce, patch centres lie within this middle part of its length
_MIN_PATCH_PX = 80.0  # a patch smaller than this (5 px radius) reads as a speck, not a bruise
_GREY = np.array([0.114, 0.587, 0.299], np.float32)  # BGR luminance weights
# Brightness of the darkest point relative to the skin is set at these skin brightnesses (0..255)
# and interpolated between. The brown's is half on dark skin (plum, cucumber, tomato), two thirds
# on bright skin: a darker bruise on a banana makes the detector's colour test cut a banana in two
# where a bruise covers much of one of its pieces.
_SKIN = (80.0, 180.0)
_CORE_PX = 6.0  # from the patch edge to its darkest core


@dataclass(frozen=True)
class Bruise:
    seed: int  # number, shape and place of the patches
    area: float  # covered fraction of the body's visible area
    style: str = "brown"  # colour and texture, a key of STYLES
    hidden: bool = False  # on the side facing away from the cameras: drawn nowhere


@dataclass(frozen=True)
class Style:
    """How a kind of defect looks: its hue, how dark against the skin, and its texture."""

    hue: tuple[float, float, float]  # BGR, any brightness
    ratio: tuple[float, float]  # darkest point's brightness over the skin's, on dark..bright skin
    keep: float  # how much of the skin's own colour is left at the darkest point
    mottle: float  # 0: smooth; up to 1: the depth varies in blotches ~3 px across
    matte: float  # how much of the gloss goes where it is


# The bruise task's brown and the subtle task's others: purple-grey (fresh impact), tan (soft,
# low contrast), black rot (mottled), russet scab (corky, speckled).
STYLES: dict[str, Style] = {
    "brown": Style((22.0, 38.0, 64.0), (0.5, 0.68), 0.2, 0.0, 0.8),
    "purple": Style((62.0, 36.0, 58.0), (0.55, 0.7), 0.25, 0.0, 0.6),
    "tan": Style((70.0, 118.0, 160.0), (0.85, 0.8), 0.35, 0.3, 0.9),
    "rot": Style((18.0, 22.0, 30.0), (0.4, 0.45), 0.15, 0.7, 0.9),
    "scab": Style((40.0, 72.0, 112.0), (0.6, 0.7), 0.3, 1.0, 1.0),
}


def random_bruise(rng: np.random.Generator) -> Bruise | None:
    """Bruised at BRUISE_FRACTION; always draws the same numbers, so objects keep their streams."""
    bruised = rng.random() < BRUISE_FRACTION
    area = float(rng.uniform(*AREA_RANGE))
    seed = int(rng.integers(0, 2**31 - 1))
    return Bruise(seed, area) if bruised else None


@dataclass(frozen=True)
class _Patch:
    cu: float  # centre, object px
    cv: float
    radius: float  # of the equal-area circle, px
    aspect: float  # >= 1: long axis over short axis
    tilt: float  # radians, long axis against u
    wobble: tuple[tuple[int, float, float], ...]  # (harmonic, relative amplitude, phase)


def _body(outline: NDArray[np.float64]) -> tuple[float, float]:
    """Area and inscribed radius of an outline, px, from the outline itself: the same at any angle
    the instance is drawn at, so a turned object keeps its bruise."""
    area = abs(float(cv2.contourArea(outline.astype(np.float32))))
    lo = outline.min(axis=0) - 2.0
    w, h = (int(x) for x in np.ceil(outline.max(axis=0) - lo) + 3)
    canvas = np.zeros((h, w), np.uint8)
    pts = np.round((outline - lo) * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(canvas, [pts], 1, shift=4)
    return area, float(cv2.distanceTransform(canvas, cv2.DIST_L2, 5).max())


def _patches(bruise: Bruise, outline: NDArray[np.float64], rng: np.random.Generator
             ) -> list[_Patch]:
    body_px, inradius = _body(outline)
    total = bruise.area * body_px
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    long = hi[0] - lo[0] > 4.0 * inradius  # banana, cucumber: u is the long axis
    # One to three patches, none a mere speck, and none so wide that it nearly spans a thin body
    # (a banana's or cucumber's width): the detector tests long or bent blobs for touching
    # objects by cutting them into pieces, and a piece that is mostly bruise looks like another
    # object. For the same reason long produce has its bruise spread along its middle, one
    # patch to each stretch, not piled on one piece or at the stalk or tip.
    widest = math.pi * (_MAX_SPAN * inradius) ** 2
    fewest = max(math.ceil(total / widest), 2 if long else 1)
    n = min(3, max(int(rng.integers(1, 4)), fewest), max(1, int(total / _MIN_PATCH_PX)))
    shares = rng.uniform(0.35 if fewest <= 1 else 0.75, 1.0, n)
    shares /= shares.sum()
    regions = [(lo, hi)] * n
    if long:
        mid, span = 0.5 * (lo[0] + hi[0]), _BODY_SPAN * (hi[0] - lo[0])
        edges = mid - 0.5 * span + span * np.arange(n + 1) / n
        regions = [(np.array([edges[i], lo[1]]), np.array([edges[i + 1], hi[1]]))
                   for i in rng.permutation(n)]
    poly = outline.astype(np.float32).reshape(-1, 1, 2)
    out: list[_Patch] = []
    for share, (r_lo, r_hi) in zip(shares, regions, strict=True):
        radius = math.sqrt(share * total / math.pi)
        aspect = float(rng.uniform(1.0, 1.8))
        tilt = float(rng.uniform(0.0, math.pi))
        wobble = tuple((k, float(rng.uniform(0.0, 0.16)), float(rng.uniform(0, 2 * math.pi)))
                       for k in (2, 3, 5))
        centre = _place(poly, r_lo, r_hi, radius * math.sqrt(aspect), out, rng)
        out.append(_Patch(centre[0], centre[1], radius, aspect, tilt, wobble))
    return out


def _place(poly: NDArray[np.float32], lo: NDArray[np.float64], hi: NDArray[np.float64],
           reach: float, others: list[_Patch], rng: np.random.Generator) -> tuple[float, float]:
    """A centre inside the body with room for the whole patch, apart from the other patches
    (merged, two would make one too wide). Both margins relax for thin produce, and the best
    place found is kept."""
    need = reach * 1.15 + _RIM_PX
    best, best_score = (0.0, 0.0), -math.inf
    for i in range(240):
        relax = 0.85 ** (i // 40)
        u, v = (float(x) for x in rng.uniform(lo, hi))
        d = cv2.pointPolygonTest(poly, (u, v), True)
        apart = min((math.hypot(u - p.cu, v - p.cv) - 1.3 * (reach + p.radius * math.sqrt(p.aspect))
                     for p in others), default=0.0)
        if d >= need * relax and apart >= -(1 - relax) * reach:
            return u, v
        score = min(d - need, apart)
        if score > best_score:
            best, best_score = (u, v), score
    return best


def _ripples(rng: np.random.Generator, u: FloatImage, v: FloatImage) -> FloatImage:
    """Irregularity written in object coordinates: a few plane waves 6-14 px long, unit spread."""
    field = np.zeros(u.shape, np.float32)
    for _ in range(6):
        phi = rng.uniform(0, 2 * math.pi)
        k = 2 * math.pi / rng.uniform(6.0, 14.0)
        field += np.cos(k * (math.cos(phi) * u + math.sin(phi) * v) + rng.uniform(0, 2 * math.pi))
    return field / math.sqrt(3.0)


def bruise_cover(bruise: Bruise, outline: NDArray[np.float64], mask: FloatImage,
                 u: FloatImage, v: FloatImage) -> tuple[FloatImage, FloatImage]:
    """Soft coverage (0..1) of the bruise on the canvas, and its depth (0..1, darkest core)."""
    rng = np.random.default_rng(bruise.seed)
    body_px = float(mask.sum())
    patches = _patches(bruise, outline, rng)
    # Signed distance-like field, px: positive inside a patch's nominal outline.
    level = np.full(mask.shape, -np.inf, np.float32)
    for p in patches:
        du, dv = u - p.cu, v - p.cv
        a = math.cos(p.tilt) * du + math.sin(p.tilt) * dv
        b = -math.sin(p.tilt) * du + math.cos(p.tilt) * dv
        s = math.sqrt(p.aspect)
        theta = np.arctan2(b * s, a / s)
        reach = np.ones_like(theta)
        for k, amp, ph in p.wobble:
            reach += amp * np.cos(k * theta + ph)
        d = np.hypot(a / s, b * s)
        level = np.maximum(level, (reach * p.radius - d).astype(np.float32))
    # Ragged, but not so much that a small patch falls apart into specks.
    mean_r = float(np.mean([p.radius for p in patches]))
    level += min(1.3, max(0.5, 0.18 * mean_r)) * _ripples(rng, u, v)
    rim = cv2.distanceTransform((mask > 0.5).astype(np.uint8), cv2.DIST_L2, 5)
    level[rim < _RIM_PX] = -np.inf
    target = bruise.area * body_px

    def cover(t: float) -> FloatImage:
        return np.clip((level - t) / _EDGE_PX + 0.5, 0.0, 1.0)

    lo, hi = -30.0, 30.0  # threshold offsets, px: coverage falls as t rises
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if float((cover(mid) * mask).sum()) > target:
            lo = mid
        else:
            hi = mid
    t = 0.5 * (lo + hi)
    alpha = cover(t) * mask
    depth = 0.65 + 0.35 * np.clip((level - t) / _CORE_PX, 0.0, 1.0)
    return alpha.astype(np.float32), depth.astype(np.float32)


def mottled(bruise: Bruise, depth: FloatImage, u: FloatImage, v: FloatImage) -> FloatImage:
    """The style's texture in the depth: blotches written in object coordinates, so they turn
    with the object."""
    amount = STYLES[bruise.style].mottle
    if amount <= 0.0:
        return depth
    rng = np.random.default_rng([bruise.seed, 1])
    field = np.zeros(u.shape, np.float32)
    for _ in range(8):
        phi = rng.uniform(0, 2 * math.pi)
        k = 2 * math.pi / rng.uniform(2.5, 5.0)
        field += np.cos(k * (math.cos(phi) * u + math.sin(phi) * v) + rng.uniform(0, 2 * math.pi))
    blotch = np.clip(0.5 + field / 4.0, 0.0, 1.0)
    return (depth * (1.0 - 0.55 * amount + 0.55 * amount * blotch)).astype(np.float32)


def apply_bruise(albedo: FloatImage, alpha: FloatImage, depth: FloatImage,
                 style: str = "brown") -> FloatImage:
    """Bruised skin: towards the style's hue, keeping a trace of the skin's, at a set fraction
    of the skin's brightness (for the brown, always well darker: on a plum the brown is darker
    than on an orange)."""
    s = alpha * depth
    inside = s > 0
    if not inside.any():
        return albedo
    st = STYLES[style]
    skin = float(np.average(albedo[inside] @ _GREY, weights=s[inside]))
    ratio = float(np.interp(skin, _SKIN, st.ratio))
    hue = np.asarray(st.hue, np.float32)
    # `keep` of the skin plus the rest in the hue comes out at `ratio` of the skin's brightness.
    brown = hue * ((ratio - st.keep) / (1.0 - st.keep) * skin / float(hue @ _GREY))
    bruised = st.keep * albedo + (1.0 - st.keep) * brown
    w = s[..., None]
    return (albedo * (1.0 - w) + bruised * w).astype(np.float32)
