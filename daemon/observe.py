"""Observer and labelling module (OLM): did the worker remove this object?

Each anterior track has a mark: the odometer reading when it passed the anterior view centre.
The same object passes the posterior view centre when the odometer reads mark + distance_cm —
belt travel, not a fixed delay, so speed changes and stops are absorbed. A posterior track within
d (the paper's tolerance: the radius of the object's circumscribing circle) of that prediction is
the object, still present: kept. Once the prediction has left the posterior view with nothing
there, the worker took it: removed."""

from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import dataclass, field, replace

from daemon.config import ObserveConfig
from daemon.events import LabelEvent
from daemon.vision.belt import BeltMotion
from daemon.vision.track import TrackSummary

# Anterior tracks waiting for their posterior verdict, at most. A verdict comes seconds after
# the anterior view; this is many minutes of a busy belt.
MAX_PENDING = 1000


@dataclass
class ObserveStats:
    labels: int = 0
    removed: int = 0
    moved: int = 0  # kept objects found only within the wider "moved" tolerance
    orphans: int = 0  # posterior objects with no anterior origin (never labelled)
    merged: int = 0  # kept objects found inside a merged blob already claimed by a neighbour
    stitched: int = 0  # anterior tracks joined to an earlier track of the same object
    blind: int = 0  # objects left unlabelled: they passed while the posterior camera was gone


@dataclass(frozen=True)
class Label:
    """The observer's verdict on one anterior object: the learner's training example, the audit
    row and the label event all come from this."""

    track: TrackSummary  # the anterior track, stitched if the object had two
    removed: bool
    frame: int  # the posterior frame being processed when it was decided
    t: float
    posterior: TrackSummary | None  # the posterior track that proved it present; None: removed
    moved: bool  # found only within the moved tolerance: the worker nudged it

    def event(self) -> LabelEvent:
        return {
            "type": "label",
            "track": self.track.id,
            "removed": self.removed,
            "frame": self.frame,
            "t": round(self.t, 4),
            "posterior_track": None if self.posterior is None else self.posterior.id,
            "moved": self.moved,
        }


@dataclass
class _Posterior:
    track: TrackSummary
    claimed: bool = False


@dataclass
class Observer:
    cfg: ObserveConfig
    distance_cm: float
    posterior_half_view_cm: float
    belt: BeltMotion
    settle_cm: float
    pending: list[TrackSummary] = field(default_factory=list)
    posterior: list[_Posterior] = field(default_factory=list)
    stats: ObserveStats = field(default_factory=ObserveStats)
    # Learned correction to distance_cm from recent matches (a tape-measured distance is rarely
    # exact, and the speed estimate has a small bias).
    _offsets: deque[float] = field(default_factory=lambda: deque(maxlen=9))
    # Odometer spans (cm) the posterior camera did not see (unplugged, reopening): no object
    # that passed it then can be called "removed". Bounded: only recent spans can matter.
    blind_spans: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=64))
    # Anterior tracks dropped unlabelled since the last drain_unlabelled().
    unlabelled: list[TrackSummary] = field(default_factory=list)

    def blind(self, odo_from: float, odo_to: float) -> None:
        """The posterior camera saw nothing while the belt ran from odo_from to odo_to."""
        if odo_to > odo_from:
            self.blind_spans.append((odo_from, odo_to))

    def add_anterior(self, track: TrackSummary) -> int:
        """Files the track for a label; returns the id the label will come under (another
        track's, when this one is that object's second)."""
        for i, other in enumerate(self.pending):
            if other.id == track.same_as or self._same_object(other, track):
                # One object, two tracks (it merged with a neighbour for a few frames and the
                # tracker lost it, or the splitter cut it and its pieces were tracked, which the
                # tracker says in same_as): one label, under the first id.
                self.pending[i] = _stitch(other, track)
                self.stats.stitched += 1
                return other.id
        self.pending.append(track)
        if len(self.pending) > MAX_PENDING:
            # Only a posterior camera that is gone while the anterior one goes on lets tracks
            # pile up here (a label is normally seconds away): the oldest go unlabelled.
            oldest = min(self.pending, key=lambda tr: tr.mark_cm)
            self.pending.remove(oldest)
            self.unlabelled.append(oldest)
            self.stats.blind += 1
        return track.id

    def _same_object(self, a: TrackSummary, b: TrackSummary) -> bool:
        """One after the other in the same place on the belt, in the same colour: an object
        cannot share its spot with another, and two tracks seen at once are two objects."""
        if a.first_frame <= b.last_frame and b.first_frame <= a.last_frame:
            return False
        d = math.hypot(a.mark_cm - b.mark_cm, a.across_cm - b.across_cm)
        near = d <= self.cfg.tolerance * min(a.radius_cm, b.radius_cm)
        return near and _chroma_gap(a, b) <= self.cfg.chroma_tolerance

    def add_posterior(self, track: TrackSummary) -> None:
        for p in self.posterior:
            if p.track.id == track.same_as:
                # Two pieces of one object: one posterior object, so one anterior track at most
                # is proved present by it, and no stranger takes the spare piece for itself.
                if not p.claimed and track.hits > p.track.hits:
                    p.track = replace(track, id=p.track.id)
                self.stats.stitched += 1
                return
        self.posterior.append(_Posterior(track))

    @property
    def offset_cm(self) -> float:
        return statistics.median(self._offsets) if self._offsets else 0.0

    def update(self, frame: int, t: float) -> list[Label]:
        """Labels that can be called now (frame/t: the posterior frame being processed)."""
        labels: list[Label] = []
        confirmed = self.belt.confirmed_odometer()
        guesses = len(self.belt.guessed) + 1
        while len(self.belt.guessed) < guesses:
            # A match that settles a guessed span (see _label) may make the objects before it
            # due: judge them again in this pass. Each round settles at least one span.
            guesses = len(self.belt.guessed)
            labels += self._judge(frame, t)
        self._prune(confirmed)
        return labels

    def _judge(self, frame: int, t: float) -> list[Label]:
        labels = []
        for a in sorted(self.pending, key=lambda tr: tr.mark_cm):
            match, moved, at_travel = self._match(a)
            if match is not None:
                labels.append(self._label(a, False, frame, t, match, moved, at_travel))
                continue
            if self._due(a):
                if self._unseen(a):
                    self.pending.remove(a)
                    self.unlabelled.append(a)
                    self.stats.blind += 1
                    continue
                labels.append(self._label(a, True, frame, t, None, False, False))
        return labels

    def _match(self, a: TrackSummary) -> tuple[_Posterior | None, bool, bool]:
        """The paper's match first: the nearest posterior object of the same colour within d of
        where belt travel puts this one. Once the object is due and none was there, one the
        worker's hands moved: within the moved tolerance, alike in size, shape and colour
        together, the nearest in position and look combined. The last of the three: whether
        the match lay where belt travel puts the object (only such a match measures the
        distance between the views)."""
        free = [
            p
            for p in self.posterior
            if not p.claimed and _chroma_gap(a, p.track) <= self.cfg.chroma_tolerance
        ]
        near = min(free, key=lambda p: self._distance(a, p.track), default=None)
        if near is not None and self._distance(a, near.track) <= self.cfg.tolerance * a.radius_cm:
            return near, False, True
        across_gap = self._across_gap(a, free)
        if across_gap is not None:
            return across_gap, False, False
        if not self._due(a):
            return None, False, False
        moved = [
            (self._distance(a, p.track) / a.radius_cm + self._look_gap(a, p.track), i, p)
            for i, p in enumerate(free)
            if self._distance(a, p.track) <= self.cfg.moved_tolerance * a.radius_cm
            and self._look_gap(a, p.track) <= 1.0
        ]
        if moved:
            return min(moved, key=lambda c: c[:2])[2], True, False
        return self._covering(a), False, False

    def _guessed(self, a: TrackSummary) -> float:
        """Belt travel since the object's mark that was extrapolated through a gap in the
        measurements (both views empty): by that much its arrival is unknown."""
        return self.belt.guessed_cm(a.mark_cm, self.belt.confirmed_odometer())

    def _across_gap(self, a: TrackSummary, free: list[_Posterior]) -> _Posterior | None:
        """After a gap in the measurements the odometer holds a guess: if the belt stood
        meanwhile, the object shows up to the guessed travel later on the odometer than belt
        travel puts it. The first posterior object in that window, in its lane and alike in
        size, shape and colour, is it (objects are taken in belt order, so none is skipped)."""
        guess = self._guessed(a)
        if guess <= 0.0:
            return None
        tol = self.cfg.tolerance * a.radius_cm
        window = []
        for p in free:
            along = p.track.mark_cm - self.distance_cm - a.mark_cm - self.offset_cm
            if (-tol <= along <= guess + tol and abs(p.track.across_cm - a.across_cm) <= tol
                    and self._look_gap(a, p.track) <= 1.0):
                window.append((along, p))
        return min(window, key=lambda c: c[0])[1] if window else None

    # A moved object keeps its size and its shape (a turn leaves both), within what segmenting
    # one object twice differs by: radius 35 %, elongation 40 %.
    SIZE_TOL = 0.35
    SHAPE_TOL = 0.4

    def _look_gap(self, a: TrackSummary, p: TrackSummary) -> float:
        """How unlike two tracks look, in units of each cue's tolerance (<= 1: alike)."""
        size = abs(math.log(p.radius_cm / a.radius_cm)) / math.log(1 + self.SIZE_TOL)
        shape = abs(math.log(p.elongation / a.elongation)) / math.log(1 + self.SHAPE_TOL)
        colour = _chroma_gap(a, p) / self.cfg.chroma_tolerance
        return max(size, shape, colour)

    def _covering(self, a: TrackSummary) -> _Posterior | None:
        """Touching neighbours can merge into one blob behind the worker. A posterior blob much
        larger than this object, whose circle holds this object's predicted centre well inside,
        is it and its neighbour together: the object is present. It may be claimed twice."""
        for p in self.posterior:
            big = p.track.radius_cm >= 1.3 * a.radius_cm
            if big and self._distance(a, p.track) <= p.track.radius_cm - 0.5 * a.radius_cm:
                return p
        return None

    def _due(self, a: TrackSummary) -> bool:
        """The belt has, by measured travel, carried the object past the posterior view (also if
        it stood through a gap in the measurements): the strict match can no longer come, so a
        looser one may be taken, or none at all."""
        along = self.belt.confirmed_odometer() - a.mark_cm - self.distance_cm - self.offset_cm
        late = self._guessed(a)  # if the belt stood through a gap, it comes this much later
        return along > self.posterior_half_view_cm + a.radius_cm + self.settle_cm + late

    def _unseen(self, a: TrackSummary) -> bool:
        """Some of its passage through the posterior view fell in a blind span: its absence
        there proves nothing."""
        centre = a.mark_cm + self.distance_cm + self.offset_cm
        lo = centre - self.posterior_half_view_cm - a.radius_cm
        hi = centre + self.posterior_half_view_cm + a.radius_cm
        return any(b0 < hi and b1 > lo for b0, b1 in self.blind_spans)

    def drain_unlabelled(self) -> list[TrackSummary]:
        out, self.unlabelled = self.unlabelled, []
        return out

    def _distance(self, a: TrackSummary, p: TrackSummary) -> float:
        along = p.mark_cm - self.distance_cm - a.mark_cm - self.offset_cm
        return math.hypot(along, p.across_cm - a.across_cm)

    def _label(
        self,
        a: TrackSummary,
        removed: bool,
        frame: int,
        t: float,
        match: _Posterior | None,
        moved: bool,
        at_travel: bool,
    ) -> Label:
        self.pending.remove(a)
        self.stats.labels += 1
        if removed:
            self.stats.removed += 1
        if match is not None:
            if match.claimed:
                self.stats.merged += 1
            match.claimed = True
            if moved:
                self.stats.moved += 1
            if at_travel:
                # Only a match where belt travel put the object measures the distance. One
                # found across a gap in the measurements lies up to the guessed travel further
                # on (the belt may have stood), and one inside a merged blob at its centre:
                # taken in, a few of them moved the median by tens of cm, after which the
                # strict match failed for every object (labelled removed) except strangers
                # that happened to lie at the wrong offset, and those kept it wrong.
                self._offsets.append(match.track.mark_cm - self.distance_cm - a.mark_cm)
                # Found where the odometer put it, so across any gap in the measurements between
                # its two views the belt ran as guessed (had it stood, the object would be late
                # by the stand). Those spans stop delaying the verdicts on the objects before
                # it; else a removed object that crossed before a gap waited the whole guessed
                # travel more, and at the end of a recording went unlabelled.
                self.belt.settle_guesses(a.mark_cm, match.track.mark_cm)
        return Label(a, removed, frame, t, None if match is None else match.track, moved)

    def _prune(self, confirmed: float) -> None:
        """Posterior tracks too far downstream for any undecided anterior track to claim."""
        horizon = 2 * self.posterior_half_view_cm + self.settle_cm + 50.0
        oldest_pending = min((a.mark_cm for a in self.pending), default=math.inf)
        keep = []
        for p in self.posterior:
            gone = confirmed - p.track.mark_cm > horizon
            unreachable = p.track.mark_cm - self.distance_cm < oldest_pending - horizon
            if p.claimed or (gone and unreachable):
                if not p.claimed:
                    self.stats.orphans += 1
                continue
            keep.append(p)
        self.posterior = keep

    def finish(self) -> None:
        """End of stream: unclaimed posterior tracks are orphans; undecided anterior tracks stay
        unlabelled rather than guessed."""
        self.stats.orphans += sum(1 for p in self.posterior if not p.claimed)
        self.posterior = []


# At most this share of a blob's colour is a touching neighbour's: a blob more than half its
# neighbour would be the neighbour's.
NEIGHBOUR_SHARE = 0.5


def _chroma_gap(a: TrackSummary, p: TrackSummary) -> float:
    """How far apart two tracks' colours are, allowing the first (the anterior track) to be its
    own colour mixed with a touching neighbour's (TrackSummary.neighbours): the distance from
    its chromaticity to the other's moved towards one of its neighbours by up to
    NEIGHBOUR_SHARE. Only a mix towards a neighbour it touched is forgiven, so the neighbour
    itself (the far end of the line) or an object of another colour still differs. One way
    only: the case seen is an anterior pair cut apart and one of it alone in the posterior
    view (the worker took the other)."""
    gap = math.dist(a.chroma, p.chroma)
    for n in a.neighbours:
        gap = min(gap, _to_mix(a.chroma, p.chroma, n))
    return gap


def _to_mix(
    q: tuple[float, float, float], own: tuple[float, float, float], n: tuple[float, float, float]
) -> float:
    """Distance from q to the mixes (1 - w) own + w n, 0 <= w <= NEIGHBOUR_SHARE."""
    d = [n[i] - own[i] for i in range(3)]
    dd = sum(x * x for x in d)
    w = 0.0 if dd == 0.0 else sum((q[i] - own[i]) * d[i] for i in range(3)) / dd
    w = min(max(w, 0.0), NEIGHBOUR_SHARE)
    return math.dist(q, tuple(own[i] + w * d[i] for i in range(3)))


def _stitch(first: TrackSummary, second: TrackSummary) -> TrackSummary:
    keep = first if first.hits >= second.hits else second
    return replace(
        keep,
        id=first.id,
        first_frame=min(first.first_frame, second.first_frame),
        last_frame=max(first.last_frame, second.last_frame),
        first_t=min(first.first_t, second.first_t),
        last_t=max(first.last_t, second.last_t),
        hits=first.hits + second.hits,
        crops=first.crops + second.crops,
    )
