"""Belt coordinates and the belt's own clockwork: speed estimated online, travel integrated.

Everything downstream (track prediction, posterior matching, jet timing) asks "how far has the
belt moved between t0 and t1", never "how many frames", so speed changes and stops are handled
in one place."""

from __future__ import annotations

import bisect
import statistics
from collections import deque
from dataclasses import dataclass

_AXES = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}


@dataclass(frozen=True)
class BeltFrame:
    """Maps image pixels to belt centimetres for one camera: `along` grows downstream from the
    view centre, `across` is the lateral offset (left of travel negative)."""

    direction: str
    px_per_cm: float
    width: int
    height: int

    @property
    def axis(self) -> tuple[float, float]:
        return _AXES[self.direction]

    def along_cm(self, cx: float, cy: float) -> float:
        ux, uy = self.axis
        return ((cx - self.width / 2) * ux + (cy - self.height / 2) * uy) / self.px_per_cm

    def across_cm(self, cx: float, cy: float) -> float:
        ux, uy = self.axis
        return ((cy - self.height / 2) * ux - (cx - self.width / 2) * uy) / self.px_per_cm

    def half_view_cm(self) -> float:
        ux, _ = self.axis
        return (self.width if ux else self.height) / 2 / self.px_per_cm

    def shift_px(self, travel_cm: float) -> tuple[float, float]:
        ux, uy = self.axis
        d = travel_cm * self.px_per_cm
        return d * ux, d * uy


class BeltMotion:
    """Online speed estimate (cm/s) from tracked objects, and the odometer it drives.

    Each frame contributes the median of its tracks' along-belt velocities; the estimate is the
    median of the last few frames' values, so one jostled object or a merge does not move it, yet
    a stop shows within a few frames. With nothing to measure, the last estimate holds."""

    def __init__(self, nominal_cm_s: float, window: int = 7, history_s: float = 600.0) -> None:
        self.speed_cm_s = nominal_cm_s
        self._recent: deque[float] = deque(maxlen=window)
        self._t: list[float] = []
        self._odo: list[float] = []
        self._history_s = history_s
        self.samples = 0
        self.measured_t: float | None = None  # last tick that had a measurement

    def advance(self, t: float, samples_cm_s: list[float]) -> None:
        """Close the clock tick at t: fix the odometer at t with the speed that was in force (the
        same value travel() extrapolated during the tick), then take in the tick's samples."""
        if not self._t:
            self._t.append(t)
            self._odo.append(0.0)
        elif t > self._t[-1]:
            self._odo.append(self._odo[-1] + self.speed_cm_s * (t - self._t[-1]))
            self._t.append(t)
            if self._t[-1] - self._t[0] > self._history_s * 1.5:
                cut = bisect.bisect_left(self._t, self._t[-1] - self._history_s)
                del self._t[:cut], self._odo[:cut]
        if samples_cm_s:
            self._recent.append(statistics.median(samples_cm_s))
            self.speed_cm_s = statistics.median(self._recent)
            self.samples += len(samples_cm_s)
            self.measured_t = t

    def odometer(self, t: float) -> float:
        """Belt travel in cm at time t (interpolated; extrapolated at the current speed)."""
        if not self._t:
            return 0.0
        if t >= self._t[-1]:
            return self._odo[-1] + self.speed_cm_s * (t - self._t[-1])
        i = bisect.bisect_right(self._t, t)
        if i == 0:
            return self._odo[0]
        t0, t1 = self._t[i - 1], self._t[i]
        o0, o1 = self._odo[i - 1], self._odo[i]
        return o0 + (o1 - o0) * (t - t0) / (t1 - t0)

    def confirmed_odometer(self) -> float:
        """Travel up to the last tick backed by a measurement. Beyond it the belt may have stopped
        unseen, so a decision that needs travel to have happened uses this."""
        return 0.0 if self.measured_t is None else self.odometer(self.measured_t)

    def travel(self, t0: float, t1: float) -> float:
        return self.odometer(t1) - self.odometer(t0)
