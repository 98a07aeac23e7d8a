"""Placing produce on the belt: which kinds, where, how far apart, and touching groups.

Objects are laid out in belt coordinates, upstream of the anterior view, before the clock starts;
the belt then carries them. Spacing is in belt distance, so a slower belt delivers fewer per second
exactly as a real feeder upstream would.

Coordinates: an object's anchor is at world x = travel_px - u_px (so larger u enters later) and
image row y_px, identical in both cameras. Offsets inside a group use the image axes (x downstream).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import numpy as np

from daemon.sim.geometry import Geometry
from daemon.sim.kinds import PAPER_KINDS, Look, Shape, make_shape, make_sprite, random_look
from daemon.sim.sprites import DEFAULT_SHADING, Shading, Sprite
from daemon.sim.style import Produce

RATE_PER_S = 1.2  # objects per second at the reference belt speed
# Spacing is belt distance: RATE_PER_S at this speed, whatever the belt's own speed.
_REFERENCE_SPEED_CM_S = 50.0
_REFERENCE_PX_PER_CM = 12.0  # the scale the px constants below were measured at
TOUCHING_FRACTION = 0.4  # of all objects, in touching mode
_EDGE_MARGIN_PX = 6  # keep every object (and most of its shadow) fully on the belt
_CLEARANCE_PX = 15  # minimum gap between separate arrivals, along the belt
ROLLING_FRACTION = 0.05  # of single round objects, which turn slowly as the belt carries them
_ROUND_KINDS = (1, 2, 5, 7)  # tomato, orange, plum, pepper: the ones that roll


@functools.lru_cache(maxsize=4096)
def shape_for(look: Look, px_per_cm: float) -> Shape:
    """Bodies are pure functions of their look, small, and asked for repeatedly while spacing."""
    if look.bruise is not None:  # a bruise is skin deep: the same body as without it
        return shape_for(replace(look, bruise=None), px_per_cm)
    return make_shape(look, px_per_cm)


@functools.lru_cache(maxsize=96)
def sprite_for(look: Look, px_per_cm: float, shading: Shading = DEFAULT_SHADING) -> Sprite:
    """Full sprites are big; only the few objects in view at once need to be kept."""
    return make_sprite(look, px_per_cm, shading)


@dataclass(frozen=True)
class Placed:
    id: int
    look: Look
    u_px: float  # sub-pixel: produce lands anywhere, not on the camera's pixel grid
    y_px: int
    group: int | None  # touching-group id, shared by the 2-3 members
    spin: float = 0.0  # radians of in-plane turn per px of belt travel (a rolling fruit)


def circle(look: Look, x: float, y: float, px_per_cm: float) -> tuple[float, float, float]:
    """Circumscribing circle (cx, cy, r) of an object whose anchor is at (x, y)."""
    s = shape_for(look, px_per_cm)
    return x + s.centre[0] - s.anchor[0], y + s.centre[1] - s.anchor[1], s.radius


def mask_overlap(a: Look, ax: int, ay: int, b: Look, bx: int, by: int, px_per_cm: float) -> int:
    """Pixels where two objects' bodies overlap, anchors at (ax, ay) and (bx, by)."""
    sa, sb = shape_for(a, px_per_cm), shape_for(b, px_per_cm)
    # Top-left corners in a common frame.
    a0x, a0y = ax - sa.anchor[0], ay - sa.anchor[1]
    b0x, b0y = bx - sb.anchor[0], by - sb.anchor[1]
    x0, y0 = max(a0x, b0x), max(a0y, b0y)
    x1 = min(a0x + sa.mask.shape[1], b0x + sb.mask.shape[1])
    y1 = min(a0y + sa.mask.shape[0], b0y + sb.mask.shape[0])
    if x1 <= x0 or y1 <= y0:
        return 0
    ma = sa.mask[y0 - a0y : y1 - a0y, x0 - a0x : x1 - a0x]
    mb = sb.mask[y0 - b0y : y1 - b0y, x0 - b0x : x1 - b0x]
    return int(np.count_nonzero(ma & mb))


@dataclass(frozen=True)
class _Member:
    look: Look
    dx: int  # anchor offset from the slot origin, image axes
    dy: int


def lay_out(geometry: Geometry, travel_end_px: int, rng: np.random.Generator,
            touching: bool, produce: Produce | None = None) -> list[Placed]:
    """Every object that can reach the anterior view before the belt has travelled travel_end_px."""
    g = geometry
    prod = produce or Produce()
    # Probability that an arrival is a group of 2-3 (mean 2.5) so that TOUCHING_FRACTION of the
    # objects are in groups: 2.5 q / (1 + 1.5 q) = f.
    f = TOUCHING_FRACTION
    p_group = f / (2.5 - 1.5 * f) if touching else 0.0
    per_slot = 1.0 + 1.5 * p_group
    slot_spacing_px = per_slot * _REFERENCE_SPEED_CM_S / RATE_PER_S * g.px_per_cm
    # Mean belt length taken by consecutive arrivals' bodies (measured over 5-minute layouts of
    # the paper's kinds at 12 px/cm); the random part of the gap makes up the rest of the mean
    # spacing. Other produce scales both, so large objects are not packed end to end.
    scale = g.px_per_cm / _REFERENCE_PX_PER_CM
    mean_extent = (170.0 if touching else 98.0) * g.px_per_cm / _REFERENCE_PX_PER_CM
    if prod != Produce():
        size = prod.size_factor()
        slot_spacing_px *= prod.spacing * size
        mean_extent *= size
    clearance = _CLEARANCE_PX * g.px_per_cm / _REFERENCE_PX_PER_CM
    mean_gap = max(20.0 * scale, slot_spacing_px - mean_extent - clearance)

    placed: list[Placed] = []
    view_left = g.view_offset_px("anterior")  # world x of the anterior image's left edge
    prev_min_x: float | None = None
    u_origin = 0.0
    group_id = 0
    while True:
        size = int(rng.integers(2, 4)) if rng.random() < p_group else 1
        members = _make_slot(size, g, rng, prod)
        xs = [circle(m.look, m.dx, m.dy, g.px_per_cm) for m in members]
        min_x = min(c[0] - c[2] for c in xs)
        max_x = max(c[0] + c[2] for c in xs)
        if prev_min_x is None:
            # First arrival enters the view about a second in: a short empty belt lets a
            # background model settle before anything moves through it.
            u_origin = g.speed_cm_s * g.px_per_cm * 1.0 - view_left + max_x
        else:
            gap = clearance + rng.exponential(mean_gap)
            u_origin += max_x - prev_min_x + gap
        if travel_end_px - u_origin + max_x < view_left:
            return placed
        prev_min_x = min_x
        shift = _lateral_shift(members, g, rng)
        gid = None
        if size > 1:
            gid = group_id
            group_id += 1
        spin = 0.0
        if size == 1 and members[0].look.kind in _ROUND_KINDS and rng.random() < ROLLING_FRACTION:
            # 0.3-1 rad per 50 cm either way: up to about 60 degrees across one view.
            spin = float(rng.uniform(0.3, 1.0) * rng.choice([-1.0, 1.0])) / (50.0 * g.px_per_cm)
        for m in members:
            placed.append(Placed(len(placed), m.look, u_origin - m.dx,
                                 m.dy + shift, gid, spin))


def _random_look(rng: np.random.Generator, prod: Produce) -> Look:
    if prod.kinds is None:  # the original draw, kept exactly (recorded clips depend on it)
        return random_look(int(rng.integers(1, len(PAPER_KINDS) + 1)), rng, prod.scale)
    return random_look(prod.kinds[int(rng.integers(0, len(prod.kinds)))], rng, prod.scale)


def _make_slot(size: int, g: Geometry, rng: np.random.Generator, prod: Produce) -> list[_Member]:
    """One arrival: a single object, or a group of objects in contact (a few px of overlap)."""
    for _ in range(30):
        members = [_Member(_random_look(rng, prod), 0, 0)]
        while len(members) < size:
            new = _attach(members, g, rng, prod)
            if new is None:
                break
            members.append(new)
        if len(members) == size and _lateral_room(members, g) is not None:
            return members
    return [_Member(_random_look(rng, prod), 0, 0)]


def _attach(members: list[_Member], g: Geometry, rng: np.random.Generator,
            prod: Produce) -> _Member | None:
    ppc = g.px_per_cm
    look = _random_look(rng, prod)
    for _ in range(10):
        base = members[int(rng.integers(0, len(members)))]
        # Mostly along the belt (produce lines up as it is tipped onto a belt), sometimes beside.
        phi = (0.0 if rng.random() < 0.5 else math.pi) + rng.uniform(-1.2, 1.2)
        bcx, bcy, br = circle(base.look, base.dx, base.dy, ppc)
        s = shape_for(look, ppc)
        off_x, off_y = s.centre[0] - s.anchor[0], s.centre[1] - s.anchor[1]

        def anchor_at(d: float, _phi: float = phi, _bcx: float = bcx, _bcy: float = bcy,
                      _ox: float = off_x, _oy: float = off_y) -> tuple[int, int]:
            return (round(_bcx + d * math.cos(_phi) - _ox), round(_bcy + d * math.sin(_phi) - _oy))

        d = math.ceil(br + s.radius + 2)
        while d > 0 and mask_overlap(base.look, base.dx, base.dy, look, *anchor_at(d), ppc) == 0:
            d -= 1
        # d is now the first distance with body contact; back off to contact or a little overlap.
        d = d + 1 - int(rng.integers(0, 4))
        ax, ay = anchor_at(d)
        others = [m for m in members if m is not base]
        if all(mask_overlap(m.look, m.dx, m.dy, look, ax, ay, ppc) <= 3 for m in others):
            return _Member(look, ax, ay)
    return None


def _lateral_room(members: list[_Member], g: Geometry) -> tuple[float, float] | None:
    """The range of lateral shifts that keeps every member fully on the belt."""
    lo, hi = -math.inf, math.inf
    for m in members:
        _, cy, r = circle(m.look, m.dx, m.dy, g.px_per_cm)
        lo = max(lo, g.belt_y0 + _EDGE_MARGIN_PX + r - cy)
        hi = min(hi, g.belt_y1 - _EDGE_MARGIN_PX - r - cy)
    return (lo, hi) if lo <= hi else None


def _lateral_shift(members: list[_Member], g: Geometry, rng: np.random.Generator) -> int:
    room = _lateral_room(members, g)
    assert room is not None  # _make_slot only returns groups that fit
    lo, hi = math.ceil(room[0]), math.floor(room[1])
    return lo + int(rng.integers(0, max(1, hi - lo + 1)))
