"""How a clip looks: belt surface, light and shadows, produce, camera; named styles and random ones.

A `Style` is everything about appearance that is not geometry or events: the same scene (seed,
options, geometry) rendered in two styles has the same objects in the same places at the same
times, so truth differs only by what the look itself changes (object sizes and kinds, where a style
sets them). `style_for(name, seed)` gives a named style, or for "random" one drawn from `seed`
alone.

TUNING and HELD-OUT (a discipline, not a convenience):
- TUNING_STYLES and random seeds in TUNING_SEEDS (0..999) may be used freely to develop and tune
  the observer.
- HELD_OUT_STYLES and random seeds in HELD_OUT_SEEDS (1000..1999) are for reporting only. Never
  tune a threshold, pick a method or debug a failure on them; report their numbers apart from the
  tuned-on ones. `tools/make_heldout.py` renders the held-out set. If a held-out clip was used to
  debug, it is burnt: move it to TUNING in a commit that says so, and add a fresh held-out one.

The "default" style reproduces the simulator's original look bit for bit (tests and recorded
numbers depend on it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from daemon.sim.kinds import MAX_RADIUS_CM, PAPER_KINDS
from daemon.sim.sprites import Shading, Triple

__all__ = ["Shading"]


@dataclass(frozen=True)
class BeltLook:
    colour: Triple = (64.0, 68.0, 66.0)  # BGR, mean of the belt surface
    texture: str = "rubber"  # rubber, fabric (woven), cardboard (fibres), pvc (smooth)
    grain: float = 0.035  # fine texture contrast
    wear: float = 0.03  # large blotches
    streaks: float = 0.02  # wear lines along the belt (static in the image)
    stains: tuple[int, int] = (8, 14)  # how many per belt loop (low, high)
    stain_strength: float = 1.0  # 1: the original faint stains; 3: clearly visible
    seam_every_cm: float = 60.0
    seam_depth: float = 0.09  # darkening of the joint's groove
    seam_kind: str = "groove"  # groove, lap (a step in brightness), zip (a row of teeth)
    marks: int = 0  # painted marks per loop: lines across, bars, arrows, blobs
    mark_colours: tuple[Triple, ...] = ()  # BGR choices for marks
    mark_strength: float = 0.8  # paint opacity


@dataclass(frozen=True)
class Surroundings:
    floor: Triple = (92.0, 100.0, 108.0)
    rail: Triple = (1.0, 0.99, 0.97)  # colour multiplier of the aluminium rail
    rail_px: int = 18
    rail_brightness: float = 1.0
    rail_edge_shadow: float = 0.18  # darkening of the belt next to the rails


@dataclass(frozen=True)
class CameraLook:
    vignette: float = 0.14
    noise_sigma: float = 2.0  # sensor noise, grey levels
    white_balance: Triple = (1.0, 1.0, 1.0)  # BGR gains
    exposure: float = 1.0
    motion_blur: float = 0.0  # shutter open this fraction of the frame interval (belt band blurs)
    defocus: float = 0.0  # Gaussian sigma, px
    jpeg_quality: int = 0  # 0: none; else every frame goes through JPEG at this quality first
    gamma: float = 1.0  # 1: linear; applied to the whole image


@dataclass(frozen=True)
class Produce:
    kinds: tuple[int, ...] | None = None  # None: the seven paper kinds, drawn as originally
    scale: tuple[float, float] = (0.9, 1.1)  # size relative to the kind's nominal size
    spacing: float = 1.0  # multiplies the mean belt distance between arrivals

    def size_factor(self) -> float:
        """Mean object length against the paper's kinds at their nominal scale."""
        kinds = self.kinds or PAPER_KINDS
        mean_r = sum(MAX_RADIUS_CM[k] for k in kinds) / len(kinds)
        paper = sum(MAX_RADIUS_CM[k] for k in PAPER_KINDS) / len(PAPER_KINDS)
        return mean_r / paper * (self.scale[0] + self.scale[1]) / 2


@dataclass(frozen=True)
class Style:
    name: str = "default"
    seed: int | None = None  # for "random"
    belt: BeltLook = field(default_factory=BeltLook)
    surroundings: Surroundings = field(default_factory=Surroundings)
    shading: Shading = field(default_factory=Shading)
    camera: CameraLook = field(default_factory=CameraLook)
    produce: Produce = field(default_factory=Produce)

    def max_radius_cm(self) -> float:
        """The largest object this style can put on the belt (geometry keeps its worker unseen)."""
        kinds = self.produce.kinds or PAPER_KINDS
        return max(MAX_RADIUS_CM[k] for k in kinds) * self.produce.scale[1]

    def kinds(self) -> tuple[int, ...]:
        """The kinds this style puts on the belt, each once, in order."""
        return tuple(sorted(set(self.produce.kinds or PAPER_KINDS)))

    def default_task(self) -> int:
        """Kind 1 where the style draws it (the original default), else its first kind."""
        kinds = self.kinds()
        return 1 if 1 in kinds else kinds[0]

    def with_belt_colour(self, bgr: Triple) -> Style:
        return replace(self, belt=replace(self.belt, colour=bgr))


DEFAULT = Style()

_PAINT = ((235.0, 235.0, 235.0), (40.0, 200.0, 235.0), (40.0, 40.0, 200.0), (40.0, 40.0, 40.0),
          (200.0, 120.0, 40.0))

# Paper kinds 1..7 and the extra shapes of kinds.py: 8 carrot (long, tapered), 9 leaf (flat,
# irregular), 10 ginger (irregular, lobed), 11 part (large, uniform white), 12 courgette (long).
_ALL_SHAPES = (1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12)


def _marked_light() -> Style:
    """A light cardboard-like belt with painted marks and seams that travel with it."""
    return Style(
        name="marked-light",
        belt=BeltLook(colour=(150.0, 172.0, 186.0), texture="cardboard", grain=0.05, wear=0.05,
                      streaks=0.015, stains=(10, 16), stain_strength=2.0, seam_every_cm=45.0,
                      seam_depth=0.22, seam_kind="lap", marks=14,
                      mark_colours=((60.0, 60.0, 60.0), (40.0, 40.0, 190.0), (200.0, 110.0, 30.0),
                                    (245.0, 245.0, 245.0)), mark_strength=0.85),
        surroundings=Surroundings(floor=(70.0, 72.0, 78.0), rail_brightness=0.9),
        shading=Shading(light=(-0.3, -0.4, 1.0), shadow_dir=(0.6, 0.8), shadow_length=1.3,
                        shadow_softness=1.6, shadow_opacity=0.4),
        camera=CameraLook(vignette=0.2, noise_sigma=3.0, white_balance=(0.95, 1.0, 1.05),
                          jpeg_quality=70),
    )


def _slow_large() -> Style:
    """Large uniform white parts on a dark textured belt (filmed slow: use --fps 90 --speed 7)."""
    return Style(
        name="slow-large",
        belt=BeltLook(colour=(38.0, 40.0, 42.0), texture="fabric", grain=0.09, wear=0.05,
                      streaks=0.03, stains=(6, 10), stain_strength=1.5, seam_every_cm=80.0,
                      seam_depth=0.15, seam_kind="zip"),
        surroundings=Surroundings(floor=(60.0, 62.0, 64.0)),
        shading=Shading(light=(0.2, -0.5, 1.0), model="wrap", shadow_dir=(-0.3, 1.0),
                        shadow_length=0.8, shadow_softness=2.0, shadow_opacity=0.5),
        camera=CameraLook(vignette=0.1, noise_sigma=2.5, motion_blur=0.3),
        # Mostly white parts (3 in 5), among cucumbers and potatoes.
        produce=Produce(kinds=(11, 11, 11, 4, 6), scale=(0.85, 1.15), spacing=1.3),
    )


def _white_fabric() -> Style:
    """HELD-OUT: a near-white woven belt under warm light, hard shadows, mild blur."""
    return Style(
        name="white-fabric",
        belt=BeltLook(colour=(196.0, 200.0, 204.0), texture="fabric", grain=0.06, wear=0.04,
                      stains=(12, 20), stain_strength=2.5, seam_every_cm=70.0, seam_depth=0.12,
                      seam_kind="zip", marks=4, mark_colours=((30.0, 30.0, 30.0),)),
        surroundings=Surroundings(floor=(120.0, 118.0, 110.0), rail_brightness=0.8),
        shading=Shading(light=(0.5, -0.3, 1.0), ambient_shift=0.05, shadow_dir=(-0.9, 0.5),
                        shadow_length=1.5, shadow_softness=0.4, shadow_opacity=0.55),
        camera=CameraLook(vignette=0.25, noise_sigma=3.5, white_balance=(0.82, 1.0, 1.12),
                          defocus=0.8, jpeg_quality=60),
        produce=Produce(kinds=_ALL_SHAPES),
    )


def _green_pvc() -> Style:
    """HELD-OUT: a smooth green PVC belt, overhead soft light, strong motion blur and noise."""
    return Style(
        name="green-pvc",
        belt=BeltLook(colour=(70.0, 110.0, 60.0), texture="pvc", grain=0.015, wear=0.06,
                      streaks=0.04, stains=(14, 22), stain_strength=3.0, seam_every_cm=50.0,
                      seam_depth=0.2, seam_kind="groove", marks=6,
                      mark_colours=((235.0, 235.0, 235.0), (40.0, 200.0, 235.0))),
        shading=Shading(light=(0.0, 0.1, 1.0), model="flat", shadow_dir=(0.1, 1.0),
                        shadow_length=0.5, shadow_softness=3.0, shadow_opacity=0.35),
        camera=CameraLook(vignette=0.3, noise_sigma=5.0, white_balance=(1.05, 1.0, 0.9),
                          exposure=1.1, motion_blur=0.6, jpeg_quality=45, gamma=0.9),
        produce=Produce(kinds=_ALL_SHAPES, scale=(0.7, 1.05)),
    )


NAMED = {
    "default": lambda: DEFAULT,
    "marked-light": _marked_light,
    "slow-large": _slow_large,
    "white-fabric": _white_fabric,
    "green-pvc": _green_pvc,
}
TUNING_STYLES: tuple[str, ...] = ("default", "marked-light", "slow-large")
HELD_OUT_STYLES: tuple[str, ...] = ("white-fabric", "green-pvc")
TUNING_SEEDS = range(0, 1000)
HELD_OUT_SEEDS = range(1000, 2000)
STYLE_NAMES: tuple[str, ...] = (*NAMED, "random")


def is_held_out(name: str, seed: int | None) -> bool:
    if name == "random":
        return seed is not None and seed in HELD_OUT_SEEDS
    return name in HELD_OUT_STYLES


def style_for(name: str, seed: int | None = None) -> Style:
    if name == "random":
        if seed is None or seed < 0:
            raise ValueError("style 'random' needs a style seed >= 0 (--style-seed N)")
        return random_style(seed)
    if name not in NAMED:
        raise ValueError(f"style must be one of {', '.join(STYLE_NAMES)}, got {name!r}")
    return NAMED[name]()


def _bgr_from_hsv(rng: np.random.Generator, value: float, saturation: float) -> Triple:
    hue = rng.uniform(0, 2 * math.pi)
    # A colour around a grey of this value: saturation moves it towards a random hue.
    offs = np.array([math.cos(hue), math.cos(hue - 2.1), math.cos(hue + 2.1)])
    bgr = value * (1.0 + saturation * offs)
    return (float(bgr[0]), float(bgr[1]), float(bgr[2]))


def random_style(seed: int) -> Style:
    """A look drawn from `seed` alone (its own stream: the scene seed does not change it)."""
    rng = np.random.default_rng([seed, 7707])
    value = float(rng.choice([rng.uniform(25, 70), rng.uniform(70, 140), rng.uniform(140, 215)]))
    belt = BeltLook(
        colour=_bgr_from_hsv(rng, value, float(rng.uniform(0.0, 0.25))),
        texture=str(rng.choice(["rubber", "fabric", "cardboard", "pvc"])),
        grain=float(rng.uniform(0.01, 0.1)),
        wear=float(rng.uniform(0.01, 0.08)),
        streaks=float(rng.uniform(0.0, 0.05)),
        stains=(int(rng.integers(0, 12)), int(rng.integers(12, 30))),
        stain_strength=float(rng.uniform(0.5, 3.5)),
        seam_every_cm=float(rng.uniform(30.0, 150.0)),
        seam_depth=float(rng.uniform(0.05, 0.3)),
        seam_kind=str(rng.choice(["groove", "lap", "zip"])),
        marks=int(rng.choice([0, 0, int(rng.integers(2, 20))])),
        mark_colours=tuple(_PAINT[int(i)] for i in rng.choice(len(_PAINT), 2, replace=False)),
        mark_strength=float(rng.uniform(0.4, 0.95)),
    )
    az = rng.uniform(0, 2 * math.pi)
    tilt = rng.uniform(0.0, 0.9)  # 0: light straight above
    light = (math.cos(az) * tilt, math.sin(az) * tilt, 1.0)
    shading = Shading(
        light=light,
        model=str(rng.choice(["dome", "wrap", "flat"])),
        ambient_shift=float(rng.uniform(-0.1, 0.15)),
        gloss_scale=float(rng.uniform(0.2, 1.6)),
        # Shadows fall away from the light; with light from above they are short and spread.
        shadow_dir=(-math.cos(az), -math.sin(az)),
        shadow_length=float(rng.uniform(0.2, 1.2) + 1.5 * tilt),
        shadow_softness=float(np.exp(rng.uniform(np.log(0.3), np.log(4.0)))),
        shadow_opacity=float(rng.uniform(0.15, 0.65)),
    )
    camera = CameraLook(
        vignette=float(rng.uniform(0.0, 0.35)),
        noise_sigma=float(rng.uniform(0.5, 6.0)),
        white_balance=(float(rng.uniform(0.8, 1.2)), 1.0, float(rng.uniform(0.8, 1.2))),
        exposure=float(rng.uniform(0.8, 1.2)),
        motion_blur=float(rng.choice([0.0, rng.uniform(0.1, 0.8)])),
        defocus=float(rng.choice([0.0, rng.uniform(0.4, 1.5)])),
        jpeg_quality=int(rng.choice([0, int(rng.integers(35, 90))])),
        gamma=float(rng.uniform(0.8, 1.25)),
    )
    floor_v = float(rng.uniform(30, 160))
    surround = Surroundings(floor=_bgr_from_hsv(rng, floor_v, 0.1),
                            rail_brightness=float(rng.uniform(0.6, 1.1)),
                            rail_edge_shadow=float(rng.uniform(0.0, 0.3)))
    n_kinds = int(rng.integers(2, len(_ALL_SHAPES) + 1))
    kinds = tuple(sorted(int(k) for k in rng.choice(_ALL_SHAPES, n_kinds, replace=False)))
    lo = float(rng.uniform(0.6, 1.0))
    # Objects no larger than 7.5 cm in radius, so the default geometry keeps the worker unseen.
    hi = min(lo + float(rng.uniform(0.1, 0.5)), 7.5 / max(MAX_RADIUS_CM[k] for k in kinds))
    produce = Produce(kinds=kinds, scale=(min(lo, hi), hi),
                      spacing=float(rng.uniform(0.8, 1.5)))
    return Style(name="random", seed=seed, belt=belt, surroundings=surround, shading=shading,
                 camera=camera, produce=produce)
