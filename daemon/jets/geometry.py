"""Where and how long a jet fires for one object: its lanes and its pulse width.

An object whose core spans two lanes fires both. A jet pushes what is in front of its nozzle: an
object straddling a lane border, fired from the nearer lane only, is struck off-centre and tends
to spin on the belt rather than leave it, and a miss costs a worker's pick; firing both lanes
strikes it on both sides of its centre. The cost is air, and a neighbour beside it in the other
lane; the core (the middle half of the object's width) is the span tested, so an object that only
grazes a border with its rim does not wake the next lane."""

from __future__ import annotations

from daemon.config import JetLane, JetsConfig

CORE = 0.5  # share of the object's diameter that counts for lane choice


def lanes_for(across_cm: float, radius_cm: float, lanes: tuple[JetLane, ...]) -> list[int]:
    """The [io] lanes whose spans the object's core overlaps; the nearest lane when the core
    falls in a gap between spans (a lane within one radius), else none."""
    lo, hi = across_cm - CORE * radius_cm, across_cm + CORE * radius_cm
    hit = [ln.io_lane for ln in lanes if ln.from_cm < hi and lo < ln.to_cm]
    if hit:
        return sorted(set(hit))
    near = min(lanes, key=lambda ln: _gap(across_cm, ln))
    return [near.io_lane] if _gap(across_cm, near) <= radius_cm else []


def _gap(x: float, lane: JetLane) -> float:
    return max(lane.from_cm - x, x - lane.to_cm, 0.0)


def pulse_ms(cfg: JetsConfig, radius_cm: float, speed_cm_s: float) -> float:
    """The time the covered share of the object's length takes to pass the jet, bounded."""
    width = 1000.0 * cfg.pulse_cover * 2 * radius_cm / max(speed_cm_s, 1e-6)
    return min(max(width, cfg.pulse_min_ms), cfg.pulse_max_ms)
