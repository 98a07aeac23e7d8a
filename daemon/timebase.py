"""The daemon's time bases, named, and the one place that converts between them.

Klipper's `clocksync.py` is the model: every clock has a name, and nothing converts a time from
one base to another except through this module. Four bases:

- **source_s**: a frame's stamp as its source gave it. A file or folder stamps `index / fps`; a
  live camera stamps its capture moment as the driver saw it (the V4L2 buffer's stamp, on
  time.monotonic()'s clock; daemon.sources.capture_stamp), a paced file the moment it is
  "grabbed", each minus its own opening time.
- **run_s** (the pipeline clock, the `t` of every event): source_s moved onto the run's common
  origin (both cameras share t = 0) by `rebase`; a frame a camera lost is a gap in the stamps,
  never a guessed correction (docs/clock.md).
- **belt_cm**: belt travel, the odometer of `BeltMotion` as a function of run_s. Positions along
  the belt and the jet schedule are written in it, because it absorbs speed changes and stops.
- **io_s**: `time.monotonic()`, what `firmware_io.Outputs.pulse(at=)` expects. Live, run_s 0 is
  the monotonic reading `io_base`, so io_s = run_s + io_base. In replay there is no I/O clock
  (io_base is None): a schedule stays in run_s and is a decision only.

The I/O module and the cameras share the machine's monotonic clock, so unlike Klipper's MCU
clock there is no drift to regress: the conversion is an offset. The one estimate on the path is
belt travel → run_s, which extrapolates at the current speed and acceleration estimate and
refuses to predict while the belt is (nearly) stopped or stopping: such a prediction would be a
guess.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

from daemon.sources.source import Frame
from daemon.vision.belt import BeltMotion


def rebase(frame: Frame, origin: float | None, base: float | None) -> Frame:
    """The frame with its source stamp moved onto the run's origin: a new Frame, never the same
    one changed (a frame may still be referenced by a queue or a test with its old stamp).
    origin: the time.monotonic() reading the source counts from; base: the run's t = 0."""
    if origin is None or base is None:
        return frame
    return replace(frame, t=frame.t + origin - base)


class Clocks:
    """Conversions between source_s, run_s, belt_cm and io_s for one run."""

    def __init__(self, fps: float, belt: BeltMotion, io_base: float | None = None,
                 wall: Callable[[], float] | None = None) -> None:
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        self.fps = fps
        self.belt = belt
        self.io_base = io_base
        # Live: the real clock (io_s, time.monotonic), to tell how late a frame is processed.
        self.wall = wall

    def run_now(self, frame_run_s: float) -> float:
        """What time it really is, in run_s, while a frame stamped frame_run_s is processed:
        live, the later of the stamp and the real clock (frames are processed after their
        stamp, by the camera's latency and the pipeline's); replay, the stamp."""
        if self.wall is None or self.io_base is None:
            return frame_run_s
        return max(frame_run_s, self.wall() - self.io_base)

    def belt_cm(self, run_s: float) -> float:
        return self.belt.odometer(run_s)

    def io_s(self, run_s: float) -> float:
        if self.io_base is None:
            raise ValueError("no I/O clock in this run (replay): a schedule stays in run time")
        return run_s + self.io_base

    def run_from_io(self, io_s: float) -> float:
        if self.io_base is None:
            raise ValueError("no I/O clock in this run (replay)")
        return io_s - self.io_base

    def run_at_belt(self, target_cm: float, now_run_s: float, min_speed_cm_s: float
                    ) -> float | None:
        """When (run_s) the odometer is predicted to read target_cm, at the current speed and
        acceleration estimate; a target already passed gives its interpolated past time. None
        while the belt runs slower than min_speed_cm_s, now or at the arrival (it is stopping):
        the arrival is then unknown, not late."""
        now_cm = self.belt.odometer(now_run_s)
        if target_cm <= now_cm:
            return _past(self.belt, target_cm, now_run_s)
        if not math.isfinite(self.belt.speed_cm_s):
            return None
        return self.belt.time_at(target_cm, now_run_s, max(min_speed_cm_s, 1e-9))


_PAST_HORIZON_S = 600.0  # BeltMotion keeps at least this much history


def _past(belt: BeltMotion, target_cm: float, now_run_s: float) -> float:
    """Inverse of the (monotone) odometer by bisection over the recorded history."""
    lo, hi = now_run_s - _PAST_HORIZON_S, now_run_s
    if belt.odometer(lo) > target_cm:
        return lo
    for _ in range(60):
        mid = (lo + hi) / 2
        if belt.odometer(mid) < target_cm:
            lo = mid
        else:
            hi = mid
    return hi
