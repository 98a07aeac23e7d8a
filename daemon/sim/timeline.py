"""Belt motion on the one simulation clock: tick k is at t = k / fps for both cameras.

Travel is integrated from a per-tick speed, so a stop is a run of ticks with zero speed and the
belt (and every object on it) stands still in both views at the same time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Stop:
    start_s: float  # speed reaches zero here
    duration_s: float


@dataclass(frozen=True)
class BeltTimeline:
    fps: float
    speed_cm_s: NDArray[np.float64]  # per tick
    travel_cm: NDArray[np.float64]  # belt travel at each tick, travel_cm[0] == 0
    stops: tuple[Stop, ...]

    @property
    def ticks(self) -> int:
        return len(self.speed_cm_s)

    def travel_px(self, px_per_cm: float) -> NDArray[np.int64]:
        """Whole pixels: for what is counted per pixel (the worker's reach, a jetted object)."""
        return np.round(self.travel_cm * px_per_cm).astype(np.int64)

    def travel_subpx(self, px_per_cm: float) -> NDArray[np.float64]:
        """What the cameras render at: a real belt does not move in whole pixels, and a real
        sensor's edge pixels carry the sub-pixel position (render.py). The belt texture and every
        object on it still move together, by the same float travel."""
        return self.travel_cm * px_per_cm


def constant_belt(ticks: int, fps: float, speed_cm_s: float) -> BeltTimeline:
    speed = np.full(ticks, speed_cm_s)
    travel = np.arange(ticks, dtype=np.float64) * (speed_cm_s / fps)
    return BeltTimeline(fps, speed, travel, ())


def varying_belt(ticks: int, fps: float, rng: np.random.Generator,
                 lo: float = 30.0, hi: float = 70.0, start: float = 50.0) -> BeltTimeline:
    """Piecewise speed between lo and hi with ramps, plus 2-4 full stops per 5 minutes."""
    t = np.arange(ticks) / fps
    duration = ticks / fps
    # Knots of a piecewise-linear speed curve: hold a speed for a while, then ramp to the next.
    knots_t, knots_v = [0.0], [start]
    while knots_t[-1] < duration:
        # The first change comes early so that short clips see the speed vary too.
        hold = rng.uniform(1.0, 5.0) if len(knots_t) == 1 else rng.uniform(4.0, 15.0)
        ramp = rng.uniform(1.0, 3.0)
        knots_t += [knots_t[-1] + hold, knots_t[-1] + hold + ramp]
        knots_v += [knots_v[-1], float(rng.uniform(lo, hi))]
    speed = np.interp(t, knots_t, knots_v)
    stops = _plan_stops(duration, rng)
    speed *= _stop_envelope(t, stops, rng)
    travel = np.concatenate([[0.0], np.cumsum(speed[:-1]) / fps])
    return BeltTimeline(fps, speed, travel, stops)


def _plan_stops(duration: float, rng: np.random.Generator) -> tuple[Stop, ...]:
    # At least one stop in any run, so even a short clip exercises "belt stopped"; in a clip too
    # short for a full 2-8 s stop it is shortened so the belt also moves before and after it.
    n = max(1, round(int(rng.integers(2, 5)) * duration / 300.0))
    lead = min(1.5, 0.15 * duration)  # moving belt before any stop, and after the last
    stops: list[Stop] = []
    for _ in range(20 * n):
        if len(stops) == n:
            break
        length = min(float(rng.uniform(2.0, 8.0)), 0.35 * duration)
        start = float(rng.uniform(lead, max(lead, duration - length - lead)))
        # Keep stops apart so each has its own ramps and some motion in between.
        if all(abs(start - s.start_s) > length + s.duration_s + 3.0 for s in stops):
            stops.append(Stop(start, length))
    return tuple(sorted(stops, key=lambda s: s.start_s))


def _stop_envelope(t: NDArray[np.float64], stops: tuple[Stop, ...],
                   rng: np.random.Generator) -> NDArray[np.float64]:
    env = np.ones_like(t)
    for stop in stops:
        down, up = rng.uniform(0.4, 0.8), rng.uniform(0.5, 1.0)
        end = stop.start_s + stop.duration_s
        e = np.interp(t, [stop.start_s - down, stop.start_s, end, end + up], [1.0, 0.0, 0.0, 1.0])
        env = np.minimum(env, e)
    return env
