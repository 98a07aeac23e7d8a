"""Per-camera exposure gain on the simulation clock: drift, mains flicker and exposure jumps.

Each camera gets its own curve (independent auto-exposure and its own lamp), which is what breaks
a background model that assumes the scene's brightness is constant.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


def steady(ticks: int) -> NDArray[np.float64]:
    return np.ones(ticks)


def varying(ticks: int, fps: float, rng: np.random.Generator) -> NDArray[np.float64]:
    t = np.arange(ticks) / fps
    return _drift(t, rng) * _flicker(t, fps, rng) * _jumps(t, rng)


def _drift(t: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
    # Two slow waves (clouds, a lamp warming up) with periods of tens of seconds: up to ~±25 %.
    amp = rng.uniform(0.18, 0.25)
    p1, p2 = rng.uniform(25.0, 80.0), rng.uniform(12.0, 35.0)
    f1, f2 = rng.uniform(0, 2 * math.pi, 2)
    wave = 0.65 * np.sin(2 * math.pi * t / p1 + f1) + 0.35 * np.sin(2 * math.pi * t / p2 + f2)
    return 1.0 + amp * wave


def _flicker(t: NDArray[np.float64], fps: float, rng: np.random.Generator) -> NDArray[np.float64]:
    # Lamps pulse at twice the mains frequency; sampled at the camera rate that aliases to a fast
    # beat (100 Hz at 30 fps -> 10 Hz), a few percent deep, plus a little frame-to-frame jitter.
    mains = 100.0 if rng.random() < 0.5 else 120.0
    alias = abs(mains - fps * round(mains / fps)) or 0.7  # exact multiple still drifts in phase
    depth = rng.uniform(0.02, 0.04)
    phase = rng.uniform(0, 2 * math.pi)
    jitter = 0.005 * rng.standard_normal(len(t))
    return 1.0 + depth * np.sin(2 * math.pi * alias * t + phase) + jitter


def _jumps(t: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
    # Auto-exposure steps: a sudden ±20-30 % change that holds for seconds and then snaps back,
    # about one a minute and at least one per run.
    duration = float(t[-1]) if len(t) else 0.0
    gain = np.ones_like(t)
    n = max(1, int(rng.poisson(duration / 60.0)))
    for _ in range(n):
        length = rng.uniform(2.0, 6.0)
        latest = max(0.1 * duration, duration - min(length, 0.5 * duration))
        start = rng.uniform(0.1 * duration, latest)
        step = rng.uniform(0.2, 0.3) * (1 if rng.random() < 0.5 else -1)
        gain[(t >= start) & (t < start + length)] *= 1.0 + step
    return gain
