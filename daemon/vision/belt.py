"""Belt coordinates and the belt's own clockwork: speed estimated online, travel integrated.

Everything downstream (track prediction, posterior matching, jet timing) asks "how far has the
belt moved between t0 and t1", never "how many frames", so speed changes and stops are handled
in one place."""

from __future__ import annotations

import bisect
import math
import statistics
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np

_AXES = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}


class _Window:
    """The last `size` values, with a sorted copy beside them: the odometer takes the median
    of its residuals every tick, and a sort of 200-300 values each time cost more than the
    rest of the tick. The median is statistics.median's, to the bit, for values that are not
    NaN (residuals of finite samples; a NaN would be deleted from the sorted copy by bisection
    at the wrong place)."""

    def __init__(self, size: int) -> None:
        self._order: deque[float] = deque(maxlen=size)
        self._sorted: list[float] = []

    def __len__(self) -> int:
        return len(self._order)

    def append(self, x: float) -> None:
        if len(self._order) == self._order.maxlen:
            del self._sorted[bisect.bisect_left(self._sorted, self._order[0])]
        self._order.append(x)
        bisect.insort(self._sorted, x)

    def extend(self, xs: Iterable[float]) -> None:
        for x in xs:
            self.append(x)

    def median(self) -> float:
        s = self._sorted
        i = len(s) // 2
        return s[i] if len(s) % 2 else (s[i - 1] + s[i]) / 2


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


@dataclass(frozen=True)
class _Held:
    """A run of ticks held off the prediction the same way (integrated as predicted until the
    run is confirmed as the belt, or dropped): its ticks, oldest first, each with its sample
    (the tick's median) or None where the tick had no samples."""

    ticks: tuple[tuple[float, float | None], ...]
    deviation: float  # of the last tick with a sample, from its prediction
    last_sampled: bool  # the run's last tick has a sample (no empty tick since)

    @property
    def start(self) -> float:
        return self.ticks[0][0]

    def last_sampled_t(self) -> float:
        return max(tk for tk, m in self.ticks if m is not None)

    def velocities(self, after: float) -> list[float]:
        """A velocity for each tick: its sample, and for a tick with none the samples around
        it interpolated in time (after: the confirming tick's velocity, the run's next)."""
        known = [(t, m) for t, m in self.ticks if m is not None]
        out: list[float] = []
        for t, m in self.ticks:
            if m is not None:
                out.append(m)
                continue
            before = [k for k in known if k[0] < t][-1]  # a run begins with a sampled tick
            nxt = next((k for k in known if k[0] > t), None)
            if nxt is None:
                out.append(after)
            else:
                w = (t - before[0]) / (nxt[0] - before[0])
                out.append(before[1] + (nxt[1] - before[1]) * w)
        return out


class BeltMotion:
    """The belt's odometer (cm) and speed, measured tick by tick from tracked objects.

    A tick is one camera frame. Each matched track reports the belt velocity it saw over the
    frame interval ending at the tick (its along-belt displacement / dt). The tick's travel is
    the consensus of those samples times the tick's length: the odometer integrates measured
    displacements, so it follows a speed change or a stop within the tick it happens in, and a
    track followed from frame to frame telescopes (its noise does not accumulate).

    Outliers (a jostled or picked object, a merge or a split moving a blob's centre): a sample
    counts when it lies within the tolerance of the prediction (the recent estimate carried on
    by its acceleration), or when most of the tick's samples agree with each other (the belt
    changed: every object on it moved alike). A tick whose samples disagree is held
    (integrated as predicted), and so are the ticks after it that are off the same way or
    have no samples: once the run is confirmed as the belt (docs/clock.md), every tick of it
    is integrated again at its own samples; a tick that agrees with the prediction ends it.
    The tolerance is a share of the speed (`REL_TOL`) or a multiple of the measurement noise,
    estimated online from how the samples scatter about each tick's consensus (pixels, px/cm
    and fps all in it), whichever is larger.

    `speed_cm_s` and `accel_cm_s2` are a straight-line fit of the last ticks' velocities (over
    `fit_s`, at least three ticks) at the last measured tick. They extrapolate the odometer
    beyond it, the acceleration no further ahead than the time it was measured over: within a
    ramp of the belt drive the fit is exact, so a prediction a tenth of a second ahead (the
    jets) does not lag the ramp. Where the belt ran steady for `steady_s` (a second, three
    times the short fit's window, so three times its ticks average the speed), the speed is a
    straight line over that longer window instead; steady means a parabola over the window
    shows no acceleration out of its noise (`_steady`), not that the window is shorter than a
    ramp (a drive's ramps take 0.4-3 s in our simulator, docs/clock.md). With nothing to
    measure, the extrapolation goes on (and `measured_t` says since when)."""

    REL_TOL = 0.25  # a belt's speed does not change by a quarter within one frame, except by
    # stopping or starting, which every object shows alike (or the next frame confirms)
    NOISE_TOL = 4.0  # robust standard deviations of one sample
    FLOOR_CM_S = 0.5  # the least tolerance: sub-pixel noise on a stopped belt is no outlier
    MIN_FIT = 3  # ticks in the speed fit, at least
    # Nothing measured for longer than this: the belt may have stopped (or sped up) unseen, so
    # the travel extrapolated over it is a guess, recorded in `guessed` (a stop takes a belt
    # drive longer than this to happen, so a shorter gap hides no stop).
    GUESS_S = 0.5

    def __init__(self, nominal_cm_s: float, history_s: float = 600.0, fit_s: float = 0.3,
                 steady_s: float = 1.0) -> None:
        self.speed_cm_s = nominal_cm_s
        self.accel_cm_s2 = 0.0
        self._nominal = nominal_cm_s
        self._t: list[float] = []
        self._odo: list[float] = []
        self._v: list[float | None] = []  # measured velocity of the segment ending at each knot
        self._history_s = history_s
        self._fit_s = fit_s
        self._steady_s = steady_s
        # The extrapolation starts at (t, odometer) of the last measured tick, with speed_cm_s
        # and accel_cm_s2; the acceleration reaches no further than the time it was fit over.
        self._anchor = (0.0, 0.0)
        self._reach_s = 0.0
        # The open tick (the last knot): its samples (a second camera may add more at the same
        # stamp), the prediction they are judged against, and the knots before it that this
        # tick may re-integrate (the held run's, or the last one), as they stood.
        self._open: list[float] = []
        self._prior = nominal_cm_s
        self._prev: list[tuple[float, float | None]] = []
        # The run of ticks held off the prediction the same way, as of the last tick, and as it
        # will be after this one.
        self._held: _Held | None = None
        self._held_next: _Held | None = None
        self._residuals = _Window(200)
        self._noise = 0.0
        self._fit_rms = _Window(300)  # residual of each tick's full fit
        self._fit_noise = 0.0  # their median: how well a parabola fits this belt as a rule
        self.samples = 0
        self._rejected_closed = 0
        self._rejected_open = 0
        self.measured_t: float | None = None  # last tick that had a measurement
        # Odometer spans (cm) extrapolated through a gap in the measurements (GUESS_S or
        # longer): their travel is a guess. Bounded: only recent spans can matter.
        self.guessed: deque[tuple[float, float]] = deque(maxlen=64)
        # Coarse samples (`coarse_sample`) weighed against the prediction by their variances:
        # the cut blobs' scatter, from their samples against the whole views around them, and
        # how fast the prediction strays from the belt, from the whole views' innovations.
        self._coarse_t: float | None = None  # the tick coarse_sample last judged
        self._open_coarse = False  # the open tick's samples are cut blobs' (coarse_sample)
        # raw, since the last whole view (bounded: a view only cut blobs cross never clears it,
        # and samples further than steady_s from a whole view are not used)
        self._coarse_open: deque[tuple[float, float]] = deque(maxlen=64)
        self._coarse_resid: deque[float] = deque(maxlen=200)
        self._whole: tuple[float, float] | None = None  # (t, velocity) of the last whole view
        self._innov: deque[tuple[float, float]] = deque(maxlen=300)  # (squared, its gap s)
        # The last reading at or beyond the last tick, (t, odometer): each track asks for the
        # travel to the frame's time, and all the odometer's state changes in `advance` only,
        # which forgets it. (So speed_cm_s and accel_cm_s2 are set nowhere else.)
        self._ahead: tuple[float, float] | None = None

    @property
    def nominal_cm_s(self) -> float:
        """The belt's configured speed (the estimate's start, and the tolerance's least scale)."""
        return self._nominal

    @property
    def oldest_t(self) -> float:
        """The earliest time the odometer still holds a reading for (history is trimmed)."""
        return self._t[0] if self._t else math.inf

    @property
    def scatter_cm_s(self) -> float:
        """The speed samples' scatter about the belt (a robust sigma), 0 until 10 are known."""
        return self._noise if len(self._residuals) >= 10 else 0.0

    @property
    def rejected(self) -> int:
        """Samples left out as outliers so far."""
        return self._rejected_closed + self._rejected_open

    # --- measuring ---------------------------------------------------------------------------

    def advance(self, t: float, samples_cm_s: list[float]) -> None:
        """Close the clock tick at t with the belt velocities measured over the frame interval
        that ends at t. A second call at the same t (the other camera's frame) adds its samples
        to the same tick."""
        self._ahead = None
        try:
            self._advance(t, samples_cm_s)
        finally:
            self._ahead = None

    def _advance(self, t: float, samples_cm_s: list[float]) -> None:
        if not self._t:
            self._t.append(t)
            self._odo.append(0.0)
            self._v.append(None)
            self._anchor = (t, 0.0)
        elif t > self._t[-1]:
            self._held = self._held_next if self._open else self._held_through(self._t[-1])
            if self._held is not None and t - self._held.last_sampled_t() >= self.GUESS_S:
                # No tick at all for GUESS_S (a camera outage): what the belt did meanwhile is a
                # guess, and a run held before it is no onset of what comes after.
                self._held = None
            self._held_next = None
            self._open = []
            self._open_coarse = False
            self._rejected_closed += self._rejected_open
            self._rejected_open = 0
            keep = len(self._held.ticks) if self._held is not None else 1
            self._prev = list(zip(self._odo[-keep:], self._v[-keep:], strict=True))
            self._prior = self.speed_at((self._t[-1] + t) / 2)
            self._t.append(t)
            self._odo.append(self._extrapolate(t))
            self._v.append(None)
            if len(self._residuals) >= 10:
                self._noise = 1.4826 * self._residuals.median()
            if self._fit_rms:
                self._fit_noise = self._fit_rms.median()
            if self._t[-1] - self._t[0] > self._history_s * 1.5:
                cut = bisect.bisect_left(self._t, self._t[-1] - self._history_s)
                del self._t[:cut], self._odo[:cut], self._v[:cut]
        if samples_cm_s:
            # coarse_sample gives a value only to a tick with no samples yet, so these are cut
            # blobs' when it judged this tick and the tick is still empty.
            coarse = self._coarse_t == t and not self._open
            if not coarse and self._open_coarse:
                # Whole views in the other camera's frame at the same stamp (a recording gives
                # both cameras one clock): they, not the cut blobs before them, measure it.
                self._open = []
            self._open_coarse = coarse
            self.samples += len(samples_cm_s)
            self._open += samples_cm_s
            self._measure()
            if not coarse:
                self._whole_view(t)

    def _whole_view(self, t: float) -> None:
        """A tick measured by whole views: how far the prediction strayed since the last one,
        and the scatter of the coarse samples between the two about the belt they bracket."""
        v = self._v[-1]
        last = self._whole
        if v is None or (last is not None and last[0] >= t):
            return
        if last is not None:
            gap = t - last[0]
            if gap <= self._steady_s:
                self._innov.append(((v - self._prior) ** 2, gap))
                for tc, s in self._coarse_open:
                    belt = last[1] + (v - last[1]) * (tc - last[0]) / gap
                    self._coarse_resid.append(abs(s - belt))
        self._coarse_open.clear()
        self._whole = (t, v)

    def _held_through(self, t: float) -> _Held | None:
        """The held run after a tick at t with no samples: it goes on (nothing contradicted
        it), unless nothing has been measured for GUESS_S, when what the belt did is a guess.
        (Dropped, a lone object's run of samples was lost each time it went unmatched for a
        frame, and 0.73 s of true samples were refused on the hard-case clip.)"""
        held = self._held
        if held is None:
            return None
        if t - held.last_sampled_t() >= self.GUESS_S:
            return None
        return replace(held, ticks=held.ticks + ((t, None),), last_sampled=False)

    def _tolerance(self, speed: float) -> float:
        # Scaled by the predicted (or the belt's nominal) speed, never by the samples: an
        # outlier would widen it for itself. The nominal keeps a drive's start from standstill
        # within it. Until the noise is known (10 residuals), the share of the speed alone.
        noise = self._noise if len(self._residuals) >= 10 else 0.0
        scale = max(abs(speed), abs(self._nominal))
        return max(self.REL_TOL * scale, self.NOISE_TOL * noise, self.FLOOR_CM_S)

    def _measure(self) -> None:
        s, p = self._open, self._prior
        m = statistics.median(s)
        tol = self._tolerance(p)
        near = [x for x in s if abs(x - p) <= tol]  # as predicted
        moved = [x for x in s if abs(x - m) <= tol and abs(x - p) > tol]  # alike, otherwise
        held = self._held
        use_held: str | None = None  # re-integrate at their samples: the held "run", or "last"
        if len(moved) >= 3 and len(moved) > 2 * len(near):
            # Most objects, several of them, moved alike and not as predicted: the belt did.
            # (Two are not enough: the two tracks of a touching pair jump together when their
            # blobs merge or split.) A run held off the same way before was the change's onset.
            v: float | None = statistics.fmean(moved)
            if held is not None and (m - p) * held.deviation > 0:
                use_held = "run"
        elif near and (len(moved) < 3 or len(near) >= len(moved)):
            v = statistics.fmean(near)
            # A sample is the difference of two positions. One position off in one frame (a
            # blob's edge or centre jittering) shows as a deviation and then its opposite, and
            # over the two ticks the object moved with the belt: the held tick was noise, not a
            # jump, and is integrated at its sample, so the odometer telescopes as it does for
            # the samples it takes. Dropped, it was replaced by the prediction while the
            # opposite half was kept: on one object's noisy samples the odometer (and the
            # speed fit on it) ratcheted away from the belt, 13 cm in the 0.6 s gap after a
            # lone object jittering at the edge of the view.
            if (held is not None and held.last_sampled
                    and abs(held.deviation + v - p) <= tol < abs(held.deviation)):
                use_held = "last"
        elif held is not None and (m - p) * held.deviation > 0 and (
                abs(m) < abs(p) or self._t[-1] - held.start >= self._fit_s):
            # Two ticks in a row off the prediction the same way, slower: the belt stopped or
            # slowed hard (a jostle, a merge or a split is a one-off jump). The held tick is
            # integrated at its sample. A drive does not jump faster (it ramps, within the
            # tolerance), so a lone object seen faster than that for a few frames is not the
            # belt; seen so for as long as a speed fit spans, the estimate is what is wrong (a
            # slowdown wrongly confirmed, a fit bent by noise), and without this the prediction
            # never came back: one object on the belt, and its samples were refused for good.
            # Confirmed, the whole run is integrated at its own samples (it was the belt):
            # left as predicted, the 0.73 s refused on the hard-case clip had lost 17.5 cm.
            v, use_held = statistics.fmean(moved or s), "run"
        else:
            v = None  # off the prediction, and not by most: wait for the next tick
        self._integrate(v, use_held)
        if v is None:
            tick = ((self._t[-1], m),)
            if held is not None and (m - p) * held.deviation > 0:
                self._held_next = _Held(held.ticks + tick, m - p, True)
            else:
                self._held_next = _Held(tick, m - p, True)
            self._rejected_open = len(s)
            return
        self._held_next = None
        self._rejected_open = sum(1 for x in s if abs(x - v) > tol)
        if self._open_coarse:
            # Cut-blob samples, already weighed against the prediction (coarse_sample): their
            # distance from it is not the belt's scatter, and a lone one at the prediction
            # would pull the noise towards zero.
            pass
        elif len(s) >= 2:
            self._residuals.extend(abs(x - v) for x in s)
        else:
            # One object in view has no consensus to scatter about: its innovation (sample
            # against prediction) stands in, a little wider. Without it a slow belt seen by one
            # object at a high frame rate (sub-pixel steps) never learned its noise, and since
            # only slowdowns are confirmed, noise ratcheted the estimate towards zero.
            self._residuals.extend(abs(x - p) for x in s)

    def _integrate(self, v: float | None, use_held: str | None) -> None:
        """Fix the knots before the last one as they stood, or re-integrated at their samples
        now that they are confirmed (use_held: the held run's ticks, or the last one's), and
        the last one at v (or as predicted, v None).

        Re-integrating moves the odometer for the times of those ticks and every reading after
        them: what was read from it before (a track's predicted position, a jet's planned
        on-edge) was the best estimate then, and each reader reads it again on its next frame
        (the schedule re-plans every tick; a pulse whose on-edge has passed is late, not fired
        blind). A frame's time never changes."""
        n = len(self._t)
        k = len(self._prev)
        if n >= k + 1:
            for i, (odo, was) in enumerate(self._prev):
                self._odo[n - 1 - k + i], self._v[n - 1 - k + i] = odo, was
        held = self._held
        redo = 0
        if use_held is not None and held is not None and v is not None:
            redo = 1 if use_held == "last" else len(held.ticks)
            vel = held.velocities(v)[-redo:]
            first = n - 1 - redo
            if first >= 1:
                for i in range(first, n - 1):
                    self._v[i] = vel[i - first]
                    self._odo[i] = self._odo[i - 1] + vel[i - first] * (self._t[i] - self._t[i - 1])
            else:
                redo = 0
        if v is None:
            return
        if n >= 2:
            self._v[-1] = v
            self._odo[-1] = self._odo[-2] + v * (self._t[-1] - self._t[-2])
        last = self.measured_t
        base = n - 2 - redo  # the knot this tick's measured travel (with the run's) starts at
        if last is not None and base >= 0 and self._t[base] - last >= self.GUESS_S:
            # the travel between the last measured tick and this tick's segment was a guess
            self.guessed.append((self.odometer(last), self._odo[base]))
        self.measured_t = self._t[-1]
        self._anchor = (self._t[-1], self._odo[-1])
        self._fit(v)

    def _fit(self, last: float) -> None:
        """Speed and acceleration at the last knot: over the steady window where the belt ran
        steady (`_steady`), else the short fit (`_fit_short`)."""
        steady = self._steady() if len(self._residuals) >= 10 else None
        if steady is not None:
            # The short fit is overruled: of it only its residual is kept (`_fit_noise`).
            self._fit_short(last, residual_only=True)
            self.speed_cm_s, self.accel_cm_s2, self._reach_s = steady, 0.0, 0.0
        else:
            self._fit_short(last)

    def _parabola(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """The least-squares parabola through the last n knots, in time and odometer from the
        last one: tau, odo, the design matrix, its coefficients and their residual's squares."""
        tau = np.array(self._t[-n:]) - self._t[-1]
        odo = np.array(self._odo[-n:]) - self._odo[-1]
        quad = np.empty((n, 3))  # np.vander(tau, 3), the same values, without its overhead
        quad[:, 0] = tau * tau
        quad[:, 1] = tau
        quad[:, 2] = 1.0
        coef, *_ = np.linalg.lstsq(quad, odo, rcond=None)
        resid = odo - quad @ coef
        return tau, odo, quad, coef, float(resid @ resid)

    def _fit_short(self, last: float, residual_only: bool = False) -> None:
        """Speed and acceleration at the last knot: a parabola through the odometer over the
        last fit_s (knots without a measurement lie on the prediction). Where it does not fit
        (its residual well above the usual, so the belt changed course inside the window: a
        ramp began or ended) the window shrinks tick by tick, down to the last segment alone.
        The acceleration is kept only where it stands out of the fit's own noise (twice its
        standard error); otherwise a straight line: a steady belt's speed is not bent by
        noise. residual_only: record the full window's residual (`_fit_rms`), no more."""
        n = 1
        start = self._t[-1] - self._fit_s
        while n < len(self._t) and (self._t[-n - 1] >= start or n <= self.MIN_FIT):
            n += 1
        usual = self.NOISE_TOL * self._fit_noise + 1e-6
        first = True
        while n > self.MIN_FIT:
            tau, odo, quad, coef, rss = self._parabola(n)
            rms = math.sqrt(rss / (n - 3))
            if first:
                self._fit_rms.append(rms)
                first = False
                if residual_only:
                    return
            if rms <= usual:
                a = 2.0 * float(coef[0])
                # Until the samples' scatter is known (10 residuals), no acceleration: the
                # residual of a parabola through the first few knots says little of their
                # noise, and on one object's samples it bent the speed to a stop, or below zero.
                known = len(self._residuals) >= 10
                if not known or not _bent(a, rms * rms, tau, quad):
                    line, *_ = np.linalg.lstsq(quad[:, 1:], odo, rcond=None)
                    self.speed_cm_s, self.accel_cm_s2, self._reach_s = float(line[0]), 0.0, 0.0
                else:
                    self.speed_cm_s, self.accel_cm_s2 = float(coef[1]), a
                    self._reach_s = float(-tau[0])
                return
            n -= 1
        self.speed_cm_s, self.accel_cm_s2, self._reach_s = last, 0.0, 0.0

    def _steady(self) -> float | None:
        """The speed of a belt that ran steady over the last steady_s: a straight line through
        all its knots, or None where it did not run steady.

        Steady: a parabola over the window shows no acceleration out of its own noise (twice
        its standard error), so no ramp began or ended inside it (a stop's kink bends it far
        out of its noise). Not also "the line fits as well as the short fit usually does": the
        odometer integrates each tick's noise, so a longer line strays further from its knots,
        and that test refused most steady windows on the twin. Then the
        speed averages three times the ticks the short fit has, and no acceleration is guessed
        from a few noisy knots: over 0.3 s alone, on the closed-loop twin, a parabola through
        five knots found a "significant" 37 cm/s^2 on a constant belt, and the objects then
        between the views were placed 4 cm off at the jet."""
        n = len(self._t) - bisect.bisect_left(self._t, self._t[-1] - self._steady_s)
        if n <= 2 * self.MIN_FIT or self._t[-1] - self._t[-n] < 2 * self._fit_s:
            return None
        tau, odo, quad, coef, rss = self._parabola(n)
        if _bent(2.0 * float(coef[0]), rss / (n - 3), tau, quad):
            return None
        line, *_ = np.linalg.lstsq(quad[:, 1:], odo, rcond=None)
        speed = float(line[0])
        # A stop's onset is in the last tick's velocity at once, but it bends a parabola over
        # the second out of its noise only from the third tick on: until then the line lagged
        # the stop (a 0.2 s prediction 1.9 cm off at -60 cm/s^2, against 1.6 by the short fit).
        # So the line gives way where the last tick lies out of the scatter of the window's
        # ticks about it (twice their standard deviation, as for the acceleration), and
        # several samples saw it: one object's sample can be its blob's edge, not the belt.
        v = [x for x in self._v[-n:] if x is not None]
        last = self._v[-1]
        if (len(v) > 2 * self.MIN_FIT and len(self._open) >= 2 and last is not None
                and _out_of_scatter(last - speed, [x - speed for x in v])):
            return None
        return speed

    # --- a coarse sample (the jets' plan, docs/jets.md "Fire time") --------------------------

    def coarse_sample(self, t: float, sample_cm_s: float) -> float | None:
        """What a coarse velocity sample over the frame ending at t (a blob cut by the edge of
        the view, followed by its own edge: on the twin its scatter was ten times a whole
        view's, 8 against 0.8 cm/s robust sigma, 11-15 cm/s rms with its tails) should count
        as in that tick. Within the tolerance of the
        prediction it is weighed against the prediction by their variances (`_coarse_gain`):
        while whole views keep the prediction on the belt it counts as the prediction, and as
        the gap since the last whole view grows, or the prediction carries a ramp, it counts
        for more (counted as the prediction always, cut blobs alone never followed a ramp, and
        the odometer fell behind it: docs/jets.md "Fire time"). Taken at its value, one such
        sample (55 or 66 cm/s on a 50 cm/s belt) became the speed fit's last knot and was
        extrapolated through the empty ticks after it, putting the next objects 4-8 cm ahead
        at the jet. Off the prediction by more than the tolerance it is returned as measured,
        so a stop seen only by a cut blob is still judged as any tick's samples are. None: the
        tick at t already has samples (the other camera's frame at the same stamp), which a
        coarse one would only blur."""
        if not self._t:
            return sample_cm_s
        if t <= self._t[-1] and self._open:
            return None
        # The prediction the tick at t is judged against (`advance` sets it for a new tick).
        p = self._prior if t <= self._t[-1] else self.speed_at((self._t[-1] + t) / 2)
        self._coarse_t = t
        self._coarse_open.append((t, sample_cm_s))
        if abs(sample_cm_s - p) > self._tolerance(p):
            return sample_cm_s
        return p + self._coarse_gain(t) * (sample_cm_s - p)

    def _coarse_gain(self, t: float) -> float:
        """The weight of a coarse sample against the prediction, by their variances (a
        Kalman gain): the prediction's grows with the time since the last whole view, at the
        rate the whole views found it strayed (their squared innovations per second of gap,
        less their own noise); the coarse sample's is its scatter about the whole views around
        it. Until both are known (10 of each), none: the prediction stands, as on a belt whose
        whole views never strayed from it."""
        if len(self._coarse_resid) < 10 or len(self._innov) < 10 or self._whole is None:
            return 0.0
        noise = self._noise if len(self._residuals) >= 10 else 0.0
        strayed = sum(e for e, _ in self._innov) - len(self._innov) * noise * noise
        rate = max(strayed, 0.0) / sum(g for _, g in self._innov)
        # The rate was learnt over gaps of up to steady_s only (_whole_view), and an empty belt
        # long after is no less predictable than one a second after: read beyond that it
        # let the first cut blobs of objects coming into view count almost raw again.
        gap = min(t - self._whole[0], self._steady_s)
        # A ramp the prediction follows may end at any moment within the gap: off by up to
        # |a| * gap, uniformly likely, a mean square of a third of its square.
        var_p = rate * gap + (self.accel_cm_s2 * min(gap, self._reach_s)) ** 2 / 3.0
        # Their mean square, not a robust scale: most cut blobs step whole pixels as a whole
        # view does, and a few are far off (their box turning as more of the object shows);
        # the weight that errs least on average is set by the variance, tails included.
        var_c = statistics.fmean(x * x for x in self._coarse_resid)
        return var_p / (var_p + var_c) if var_p > 0 else 0.0

    # --- reading -----------------------------------------------------------------------------

    def speed_at(self, t: float) -> float:
        """The speed predicted for t (at or after the last measured tick)."""
        tau = min(max(t - self._anchor[0], 0.0), self._reach_s)
        v = self.speed_cm_s + self.accel_cm_s2 * tau
        return 0.0 if self.speed_cm_s * v < 0 else v  # a slowing belt stops, it does not turn

    def _ramp(self) -> float:
        """How long the acceleration applies beyond the anchor: its reach, or until a stop."""
        v, a = self.speed_cm_s, self.accel_cm_s2
        if a and v * (v + a * self._reach_s) < 0:
            return -v / a
        return self._reach_s

    def _extrapolate(self, t: float) -> float:
        """Odometer at t from the last measured tick."""
        t0, odo0 = self._anchor
        tau = max(t - t0, 0.0)
        v, a = self.speed_cm_s, self.accel_cm_s2
        r = min(tau, self._ramp())
        return odo0 + v * r + a * r * r / 2 + self.speed_at(t0 + r) * (tau - r)

    def time_at(self, target_cm: float, now: float, min_speed_cm_s: float) -> float | None:
        """When (at or after now, the last tick or later) the odometer is predicted to read
        target_cm, at the current speed and acceleration. None while the belt runs slower than
        min_speed_cm_s now, or will at the arrival (it is stopping): the arrival is then
        unknown, not late."""
        if self.speed_at(now) < min_speed_cm_s:
            return None
        t0, odo0 = self._anchor
        offset = self._odo[-1] - self._extrapolate(self._t[-1]) if self._t else 0.0
        d = target_cm - offset - odo0  # along the extrapolation, from the anchor
        v, a, ramp = self.speed_cm_s, self.accel_cm_s2, self._ramp()
        in_ramp = v * ramp + a * ramp * ramp / 2
        if d <= in_ramp:
            # the root of v tau + a tau^2 / 2 = d, in the form that stays exact as a -> 0
            tau = 2 * d / (v + math.sqrt(max(v * v + 2 * a * d, 0.0)))
        else:
            v_end = self.speed_at(t0 + ramp)
            if v_end <= 0:
                return None
            tau = ramp + (d - in_ramp) / v_end
        arrival = max(t0 + tau, now)
        return None if self.speed_at(arrival) < min_speed_cm_s else arrival

    def odometer(self, t: float) -> float:
        """Belt travel in cm at time t (interpolated; extrapolated beyond the last tick)."""
        if not self._t:
            return 0.0
        if t >= self._t[-1]:
            if self._ahead is not None and self._ahead[0] == t:
                return self._ahead[1]
            odo = self._odo[-1] + self._extrapolate(t) - self._extrapolate(self._t[-1])
            self._ahead = (t, odo)
            return odo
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

    def guessed_cm(self, from_cm: float, to_cm: float) -> float:
        """How much of the odometer between two readings was extrapolated through a gap in the
        measurements (a guess that may be off by up to itself: the belt may have stood)."""
        return sum(max(0.0, min(b, to_cm) - max(a, from_cm)) for a, b in self.guessed)

    def settle_guesses(self, from_cm: float, to_cm: float) -> None:
        """The travel between two readings was measured after all (an object seen on both sides,
        where the odometer put it): the guessed spans within them were right, no longer guesses."""
        kept = [(a, b) for a, b in self.guessed if not (from_cm <= a and b <= to_cm)]
        self.guessed.clear()
        self.guessed.extend(kept)

    def travel(self, t0: float, t1: float) -> float:
        return self.odometer(t1) - self.odometer(t0)


# The odometer's fits ran numpy's SVD (pinv) and statistics' exact rational arithmetic (stdev)
# every tick, for a comparison each: they cost more than all the rest of the tick. The same
# quantities in closed floating-point form decide every comparison but a knife-edge one (within
# a relative _MARGIN, far wider than the two forms' rounding), which is left to the exact form,
# so each decision is the one pinv or stdev gives, to the bit.
_MARGIN = 1e-6


def _bent(a: float, var: float, tau: np.ndarray, quad: np.ndarray) -> bool:
    """Whether an acceleration a stands out of a parabola fit's noise: |a| above twice its
    standard error, sqrt(var * pinv(quad.T @ quad)[0, 0]) (var: the residual's variance)."""
    limit = 2.0 * 2.0 * math.sqrt(max(var * _inv00(tau.tolist()), 0.0))
    if abs(abs(a) - limit) > _MARGIN * limit:
        return abs(a) > limit
    cov = var * np.linalg.pinv(quad.T @ quad)
    return abs(a) > 2.0 * 2.0 * math.sqrt(max(float(cov[0, 0]), 0.0))


# The closed form answers only where G = V.T @ V (V = np.vander(tau, 3)) is this well
# conditioned: det(G) / trace(G)^3 bounds its smallest eigenvalue over its largest from below, so
# above 1e-8 both forms are good to ~1e-8 relative (far inside _MARGIN), and pinv, which drops
# only eigenvalues under 1e-15 of the largest, inverts G whole. Below it (knots in near pairs,
# two cameras stamped microseconds apart, few of them) pinv decides.
_WELL_CONDITIONED = 1e-8


def _inv00(tau: list[float]) -> float:
    """inv(V.T @ V)[0, 0] for V = np.vander(tau, 3): one over what is left of tau^2 once
    regressed on tau and 1 (centred, so nothing cancels much). NaN where the design is not well
    conditioned (_WELL_CONDITIONED), for pinv to decide."""
    n = len(tau)
    m1 = sum(tau) / n
    m2 = sum(x * x for x in tau) / n
    suu = suw = sww = s4 = 0.0
    for x in tau:
        u, w = x - m1, x * x - m2
        suu += u * u
        suw += u * w
        sww += w * w
        s4 += x**4
    left = sww - suw * suw / suu if suu > 0.0 else 0.0
    trace = s4 + n * m2 + n
    det = n * suu * left  # det(G): n times the centred 2 x 2 Gram matrix's determinant
    if left <= 0.0 or det <= _WELL_CONDITIONED * trace**3:
        return math.nan
    return 1.0 / left


def _out_of_scatter(d: float, xs: list[float]) -> bool:
    """Whether |d| > 2 statistics.stdev(xs)."""
    n = len(xs)
    mean = sum(xs) / n
    limit = 2.0 * math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1))
    if abs(abs(d) - limit) > _MARGIN * limit:
        return abs(d) > limit
    return abs(d) > 2.0 * statistics.stdev(xs)
