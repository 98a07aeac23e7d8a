"""Marks of the belt itself, recognised because they come round again with the belt loop.

A painted line, a bar, a dot or a seam travels with the belt exactly like produce, and in one
frame a flat mark and a flat object look alike (no shading, no shadow under diffuse light). What
no object does is come back: the belt is a loop, so a mark passes the camera again after one loop
of travel, at the same place across the belt, with the same size, shape and colour. Produce
passes once.

So every finished track leaves a signature (where it was on the belt by the odometer, across
the belt, size, elongation, chromaticity). Pairs of alike signatures vote for the travel between
them; the loop length is the travel most votes agree on. Once it is known, a new track alike to
one seen a loop (or two) earlier at that belt position is a mark: it is not an object, though it
keeps the memory fresh. Nothing is suppressed before the loop has been seen to repeat, so a
belt with no marks (or one never seen twice) is left exactly as it was."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from daemon.events import DetectionEvent
from daemon.vision.belt import BeltFrame, BeltMotion
from daemon.vision.detect import Blob
from daemon.vision.track import TrackSummary, TrackUpdate

# Alike: the same thing seen again. A mark seen on the next loop differs only by noise in
# placement (a pixel or two) and by the odometer's drift over a loop.
ACROSS_CM = 1.0
RADIUS_RATIO = 1.15
ELONGATION_RATIO = 1.25
CHROMA = 0.03
# A mark judged at its first few detections, against one seen a loop ago at that belt position
# (to a few cm along and a cm across): its outline may be looser (a thin line comes and goes in
# pieces, its box with them), its colour may not.
SHAPE_SLACK = 1.5
# The travel between two passes of one mark agrees to this share of the loop (the odometer's
# error over a loop: speed estimated to about a per cent), and never better than a few cm.
LOOP_TOLERANCE = 0.01
MIN_TOLERANCE_CM = 5.0
# A track is a mark when it lies where an alike one lay a loop ago to within this many spreads
# of the loop's votes (how well the odometer registers the belt over a loop: a few mm at a
# steady speed, more where the speed changes), and never closer than MIN_MATCH_CM (placement).
MATCH_SPREADS = 4.0
MIN_MATCH_CM = 2.0
# A loop is at least this many view lengths: the belt runs round two pulleys beyond the views.
MIN_LOOP_VIEWS = 2.0
# Alike pairs that must agree on the loop length before any track is called a mark, and how
# many times more than chance would put there. Unrelated produce alike by chance spreads its
# votes evenly over every travel (more of them the longer it runs); a belt's marks stack on one.
MIN_VOTES = 5
OVER_CHANCE = 8.0
# Windows' worth of travel beside a candidate loop (half on each side) whose votes measure the
# chance level there (see `_loop`).
NEIGHBOURHOOD = 5
MEMORY = 600  # signatures kept: a few loops of a marked belt, hours of produce
VOTES = 600
# Tracks awaiting their verdict or their end: a view holds a handful; tracks that die young
# (specks, flicker) are never decided, so the oldest are let go beyond this.
PENDING = 256
CHROMA_SAMPLES = 16


@dataclass(frozen=True)
class Signature:
    belt_cm: float  # odometer reading when it was at the view centre
    across_cm: float
    radius_cm: float
    elongation: float
    chroma: tuple[float, float, float]

    def alike(self, other: Signature, slack: float = 1.0) -> bool:
        return (
            abs(self.across_cm - other.across_cm) <= ACROSS_CM
            and _ratio(self.radius_cm, other.radius_cm) <= RADIUS_RATIO**slack
            and _ratio(self.elongation, other.elongation) <= ELONGATION_RATIO**slack
            and max(abs(a - b) for a, b in zip(self.chroma, other.chroma, strict=True)) <= CHROMA
        )


@dataclass
class MarkStats:
    marks: int = 0  # tracks recognised as marks of the belt
    loop_cm: float | None = None
    match_cm: float = MIN_MATCH_CM  # along the belt, per loop of travel


class BeltMarks:
    def __init__(self, view_cm: float) -> None:
        self.min_loop_cm = MIN_LOOP_VIEWS * view_cm
        self._seen: deque[Signature] = deque(maxlen=MEMORY)
        self._votes: deque[float] = deque(maxlen=VOTES)
        self.stats = MarkStats()

    @property
    def loop_cm(self) -> float | None:
        return self.stats.loop_cm

    def _tolerance(self, travel_cm: float) -> float:
        return max(MIN_TOLERANCE_CM, LOOP_TOLERANCE * travel_cm)

    def is_mark(self, sig: Signature) -> bool:
        """Whether this track is something seen a loop ago at this belt position and, once the
        memory reaches two loops back, two loops ago as well: produce alike by chance to what
        lay there one loop earlier is common on a belt of one kind (a few per cent of objects
        on our busy clips); alike to both passes it is not, while a mark is there every loop."""
        loop = self.stats.loop_cm
        if loop is None:
            return False
        seen = {1: False, 2: False}
        for old in self._seen:
            travel = sig.belt_cm - old.belt_cm
            for k in (1, 2):
                on_loop = abs(travel - k * loop) <= k * self.stats.match_cm
                if on_loop and sig.alike(old, SHAPE_SLACK):
                    seen[k] = True
        reach = sig.belt_cm - self._seen[0].belt_cm if self._seen else 0.0
        if reach >= 2 * loop + 2 * self.stats.match_cm:
            return seen[1] and seen[2]
        return seen[1]

    def add(self, sig: Signature) -> None:
        """Take in a finished track (a mark's too: the memory stays fresh)."""
        for old in self._seen:
            travel = sig.belt_cm - old.belt_cm
            if travel >= self.min_loop_cm and sig.alike(old):
                self._votes.append(travel)
        self._seen.append(sig)
        self._loop()

    def _loop(self) -> None:
        """The loop: the travel most alike pairs agree on (the shortest, of equal support: twice
        the loop gathers votes too), and how closely they agree; None while too few agree."""
        self.stats.loop_cm = None
        if len(self._votes) < MIN_VOTES:
            return
        votes = np.sort(np.fromiter(self._votes, np.float64))
        tol = np.maximum(MIN_TOLERANCE_CM, LOOP_TOLERANCE * votes)
        lo = np.searchsorted(votes, votes - tol, side="left")
        hi = np.searchsorted(votes, votes + tol, side="right")
        support = hi - lo
        i = int(np.argmax(support))  # the first of the best: the shortest travel
        span = max(float(votes[-1] - votes[0]), 2 * float(tol[i]))
        chance = len(votes) * 2 * float(tol[i]) / span
        # Chance votes are not spread evenly: pairs a short travel apart are commoner than
        # pairs far apart (memory reaches only so far back), so the votes beside the peak,
        # not the mean over the span, say how many chance puts in its window. On a 4-minute
        # clip of tomatoes with no marks at all, 7 votes in a window where the span's mean gave
        # 0.8 made a "loop" of 16.6 m out of produce (the simulated belt's is 7.2 m), and a
        # tomato alike to two others one and two such loops back was dropped as a mark; the
        # five windows' worth beside it held 7, a chance level of 1.4.
        v, t = float(votes[i]), float(tol[i])
        beside = (int(np.searchsorted(votes, v + (NEIGHBOURHOOD + 1) * t, side="right"))
                  - int(np.searchsorted(votes, v - (NEIGHBOURHOOD + 1) * t, side="left"))
                  - int(support[i]))
        chance = max(chance, beside / NEIGHBOURHOOD)
        if support[i] < max(MIN_VOTES, OVER_CHANCE * chance):
            return
        agree = votes[lo[i] : hi[i]]
        loop = float(np.median(agree))
        spread = 1.4826 * float(np.median(np.abs(agree - loop)))
        self.stats.loop_cm = loop
        self.stats.match_cm = max(MIN_MATCH_CM, MATCH_SPREADS * spread)


def _ratio(a: float, b: float) -> float:
    lo, hi = min(a, b), max(a, b)
    return math.inf if lo <= 0 else hi / lo


class MarkFilter:
    """One camera's marks: decides each track once, at its first detections, and holds back the
    detections (and the finished track) of those that are marks of the belt."""

    def __init__(self, geom: BeltFrame, belt: BeltMotion) -> None:
        self.geom = geom
        self.belt = belt
        self.marks = BeltMarks(2 * geom.half_view_cm())
        self._verdicts: dict[int, bool] = {}
        self._chroma: dict[int, list[tuple[float, float, float]]] = {}

    def detections(self, update: TrackUpdate, blobs: list[Blob]) -> list[DetectionEvent]:
        """The update's detections less those of marks."""
        for blob, tid in zip(blobs, update.blob_tracks, strict=True):
            if tid is not None and tid not in self._verdicts and not blob.clipped:
                samples = self._chroma.setdefault(tid, [])
                if len(samples) < CHROMA_SAMPLES:
                    samples.append(_chroma(blob.colour))
        _bound(self._chroma)
        fresh: dict[int, list[DetectionEvent]] = {}
        for ev in update.detections:
            tid = int(ev["track"])
            if tid not in self._verdicts:
                fresh.setdefault(tid, []).append(ev)
        for tid, events in fresh.items():
            chroma = self._chroma.pop(tid, [])
            self._verdicts[tid] = bool(chroma) and self.marks.is_mark(
                self._signature(events, chroma)
            )
        out = [ev for ev in update.detections if not self._verdicts.get(int(ev["track"]))]
        _bound(self._verdicts)
        self.marks.stats.marks += sum(1 for tid in fresh if self._verdicts[tid])
        return out

    def finished(self, track: TrackSummary) -> bool:
        """Takes a finished track in; True if it is a mark (not an object)."""
        self._chroma.pop(track.id, None)
        mark = self._verdicts.pop(track.id, False)
        self.marks.add(
            Signature(track.mark_cm, track.across_cm, track.radius_cm, track.elongation,
                      track.chroma)
        )
        return mark

    def _signature(
        self, events: list[DetectionEvent], chroma: list[tuple[float, float, float]]
    ) -> Signature:
        g = self.geom
        belt = [self.belt.odometer(float(e["t"])) - g.along_cm(e["cx"], e["cy"]) for e in events]
        across = [g.across_cm(e["cx"], e["cy"]) for e in events]
        radius = [0.5 * math.hypot(e["w"], e["h"]) / g.px_per_cm for e in events]
        elong = [max(e["w"], e["h"]) / max(min(e["w"], e["h"]), 1e-6) for e in events]
        c = np.median(np.array(chroma), axis=0)
        return Signature(
            float(np.median(belt)), float(np.median(across)), float(np.median(radius)),
            float(np.median(elong)), (float(c[0]), float(c[1]), float(c[2])),
        )


def _bound(pending: dict[int, Any]) -> None:
    while len(pending) > PENDING:
        del pending[next(iter(pending))]  # the oldest first


def _chroma(colour: tuple[float, float, float]) -> tuple[float, float, float]:
    s = max(sum(colour), 1e-6)
    return colour[0] / s, colour[1] / s, colour[2] / s
