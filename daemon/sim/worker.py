"""The human in the picking area: removes the task's kind (or, in the bruise task, bruised
produce), errs sometimes, and nudges produce.

Three ways a kept object moves: a hand brushes it in passing ("nudge", NUDGE_RATE of kept
objects, 0.3-1.5 radii), a touching neighbour was picked ("jostle"), and, when `hands` > 0, the
hands picking an object move a kept neighbour near it ("hands": with probability `hands`, shifted
0.5-1.5 radii and turned by 10-45 degrees), as the issue's real footage shows.

Decisions are made for every object up front (from its own random stream), and take effect when
the object passes the worker's position between the two views; neither camera sees the act.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from daemon.sim.geometry import Geometry
from daemon.sim.kinds import Look, rotated
from daemon.sim.layout import Placed, circle

BRUISE_TASK = 0  # the task number that means "remove bruised objects, of any kind"
NUDGE_RATE = 0.03  # of kept objects, moved by the worker's hand in passing
JOSTLE_RATE = 0.3  # a touching neighbour of a removed object is disturbed
_EDGE_MARGIN_PX = 6
_HANDS_NEAR_CM = 6.0  # a kept object this close (rim to rim) to a picked one may be moved


@dataclass(frozen=True)
class Nudge:
    dx: int  # anchor shift, canvas axes (x downstream)
    dy: int
    look: Look  # possibly rotated
    cause: str  # "nudge" (hand brushed it), "jostle" (a touching neighbour was picked) or
    # "hands" (moved by the hands picking a neighbour)


@dataclass(frozen=True)
class Outcome:
    target: bool  # what the task wanted
    removed: bool  # what the worker did
    nudge: Nudge | None


def is_target(look: Look, task: int) -> bool:
    if task == BRUISE_TASK:
        return look.bruise is not None
    return look.kind == task


def decide(objects: list[Placed], task: int, worker_error: float, geometry: Geometry,
           rng: np.random.Generator, hands: float = 0.0,
           hands_rng: np.random.Generator | None = None) -> dict[int, Outcome]:
    removed: dict[int, bool] = {}
    for o in objects:
        target = is_target(o.look, task)
        # Misses a target at worker_error; takes a non-target at half that rate.
        draw = rng.random()
        removed[o.id] = draw >= worker_error if target else draw < worker_error / 2
    # Post-worker circles of everything still on the belt, updated as nudges are placed so two
    # nudged neighbours cannot be pushed into each other.
    where = {o.id: _circle(o, o.look, 0, 0, geometry) for o in objects if not removed[o.id]}
    by_group: dict[int, list[Placed]] = {}
    for o in objects:
        if o.group is not None:
            by_group.setdefault(o.group, []).append(o)

    near_pick = _near_picks(objects, removed, geometry) if hands > 0 else set()
    hrng = hands_rng if hands_rng is not None else np.random.default_rng(0)
    outcomes: dict[int, Outcome] = {}
    for o in objects:
        nudge = None
        if not removed[o.id]:
            mates = by_group.get(o.group, []) if o.group is not None else []
            lost_mate = any(removed[m.id] for m in mates if m.id != o.id)
            if o.id in near_pick and hrng.random() < hands:
                nudge = _try_nudge(o, "hands", (0.5, 1.5), mates, where, geometry, hrng,
                                   turn=(math.radians(10), math.radians(45)))
            elif lost_mate and rng.random() < JOSTLE_RATE:
                nudge = _try_nudge(o, "jostle", (0.2, 0.6), mates, where, geometry, rng)
            elif rng.random() < NUDGE_RATE:
                nudge = _try_nudge(o, "nudge", (0.3, 1.5), mates, where, geometry, rng)
            if nudge is not None:
                where[o.id] = _circle(o, nudge.look, nudge.dx, nudge.dy, geometry)
        outcomes[o.id] = Outcome(is_target(o.look, task), removed[o.id], nudge)
    return outcomes


def _near_picks(objects: list[Placed], removed: dict[int, bool], g: Geometry) -> set[int]:
    """Kept objects within reach of the hands that pick a neighbour."""
    picked = [_circle(o, o.look, 0, 0, g) for o in objects if removed[o.id]]
    near = _HANDS_NEAR_CM * g.px_per_cm
    out = set()
    for o in objects:
        if removed[o.id]:
            continue
        cx, cy, r = _circle(o, o.look, 0, 0, g)
        if any(math.hypot(cx - px, cy - py) < r + pr + near for px, py, pr in picked):
            out.add(o.id)
    return out


def _circle(o: Placed, look: Look, dx: int, dy: int, g: Geometry) -> tuple[float, float, float]:
    # Belt frame: x = -u (downstream positive), so positions of different objects compare directly.
    return circle(look, -o.u_px + dx, o.y_px + dy, g.px_per_cm)


def _try_nudge(o: Placed, cause: str, reach: tuple[float, float], mates: list[Placed],
               where: dict[int, tuple[float, float, float]], g: Geometry,
               rng: np.random.Generator,
               turn: tuple[float, float] | None = None) -> Nudge | None:
    _, _, r = where[o.id]
    old = where[o.id]
    for _ in range(8):
        # Never so far that a camera could see the object move (nor beyond NUDGE_MAX_CM).
        dist = min(rng.uniform(*reach) * r, g.nudge_limit_px(r))
        phi = rng.uniform(0, 2 * math.pi)
        if turn is not None:  # the hands always turn what they move
            look = rotated(o.look, rng.uniform(*turn) * rng.choice([-1.0, 1.0]))
        else:
            look = rotated(o.look, rng.uniform(-0.7, 0.7)) if rng.random() < 0.5 else o.look
        dx, dy = round(dist * math.cos(phi)), round(dist * math.sin(phi))
        cx, cy, cr = _circle(o, look, dx, dy, g)
        if not (g.belt_y0 + _EDGE_MARGIN_PX + cr <= cy <= g.belt_y1 - _EDGE_MARGIN_PX - cr):
            continue
        mate_ids = {m.id for m in mates}
        if all(_clear((cx, cy, cr), c, old, oid in mate_ids)
               for oid, c in where.items() if oid != o.id):
            return Nudge(dx, dy, look, cause)
    return None


def _clear(new: tuple[float, float, float], other: tuple[float, float, float],
           old: tuple[float, float, float], mate: bool) -> bool:
    d_new = math.hypot(new[0] - other[0], new[1] - other[1])
    if mate:
        # A touching neighbour may stay in contact, but a nudge never pushes further into it.
        return d_new >= math.hypot(old[0] - other[0], old[1] - other[1])
    return d_new >= new[2] + other[2] + 2.0
