"""The jet stage of the pipeline: anterior tracks and predictions in, rejects out; and the label
rules that keep learning honest while the jets fire.

    anterior track finished ─► geometry kept until its prediction
    prediction ─► Decider (mode, trust gate, audit draw) ─► Schedule (belt travel) ─► reject
    label ─► judged by the gate if the worker decided it; trainable unless the jets removed it

`physical` says whether a pulse can change what the posterior camera sees: true live (the jets
exist), false in replay of recorded footage, where rejects are decisions only, every label is the
worker's, and nothing counts as a jet miss.

Label rules while physical (docs/jets.md, "Honest labels"):
- fired, gone at the posterior view: the jets or the worker took it; nobody knows which, so it is
  neither a training label nor judged.
- fired, still there: a jet miss. Counted, logged; its label (kept) is the worker's and trains.
  It is not judged: only a failed jet lets it be seen, so it is no random sample of would-fire
  objects, and would bias the precision stratum.
- audited, or not fired: the worker decided. Trains, and is judged.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from daemon.config import Config
from daemon.events import RejectEvent
from daemon.jets.decide import Decider, Decision
from daemon.jets.gate import TrustGate
from daemon.jets.schedule import Commit, Schedule
from daemon.timebase import Clocks
from daemon.vision.track import TrackSummary

log = logging.getLogger("vegbot.jets")

DEFAULT_VALVE_MS = 10.0  # [io] valve_response_ms's default, when there is no [io] table
# Objects waiting for their label: far more than ever cross between the views at once; a track
# the observer never labels (end of a stream, a lost posterior) must not grow memory forever.
PENDING_MAX = 5000


@dataclass
class JetStats:
    decided: int = 0
    fired: int = 0  # pulses committed (rejects written)
    audited: int = 0  # would-fire objects left to the worker
    jet_misses: int = 0  # fired at, yet seen at the posterior view
    jetted: int = 0  # fired at and gone: labels withheld from learning
    worker_picks: int = 0  # objects the worker removed that the jets did not fire at
    labels: int = 0


@dataclass(frozen=True)
class JetOutcome:
    """What the audit row records about the jets for one object."""

    fired: bool
    audited: bool
    jet_miss: bool
    lane: int | None
    planned_on_s: float | None  # run seconds
    p_remove: float


@dataclass
class JetStage:
    cfg: Config
    clocks: Clocks
    physical: bool = False
    fire: Any = None  # Callable[[Commit], None]: live, to the outputs
    stats: JetStats = field(default_factory=JetStats)
    outcomes: dict[int, JetOutcome] = field(default_factory=dict)  # labelled, for the audit row
    # Told of every decision with the track it is for (None: its track never reached the
    # stage): the twin's truth links decisions to the objects on its belt.
    on_decision: Any = None  # Callable[[Decision, TrackSummary | None], None]

    def __post_init__(self) -> None:
        j = self.cfg.jets
        self.gate = TrustGate(j)
        self.decider = Decider(j, self.cfg.learn.threshold, self.gate)
        valve_ms = self.cfg.io.valve_response_ms if self.cfg.io is not None else DEFAULT_VALVE_MS
        self.schedule = Schedule(j, self.clocks, valve_ms / 1000.0, self.fire)
        self._tracks: dict[int, TrackSummary] = {}
        self._decisions: dict[int, Decision] = {}
        self._commits: dict[int, Commit] = {}
        self._model = 0
        self._model_since = 0.0
        if j.mode == "active":
            log.warning("jets in ACTIVE mode: firing at every p_remove >= %.2f, trust gate "
                        "ignored (commissioning only)", self.cfg.learn.threshold,
                        extra={"JETS_MODE": "active"})

    def attach(self, fire: Any) -> None:
        """Live: pulses now go to real jets (fire: Callable[[Commit], None]), so the posterior
        view shows their effect and the label rules for fired objects apply."""
        self.physical = True
        self.fire = fire
        self.schedule.fire = fire

    def on_track(self, tr: TrackSummary) -> None:
        self._tracks[tr.id] = tr

    def step(self, events: Sequence[Mapping[str, Any]], frame: int, t: float,
             learner_alive: bool | None) -> list[RejectEvent]:
        """After each frame: decide on new predictions, re-plan, commit; reject events out.
        learner_alive: None when this run has no learner (then nothing is ever decided)."""
        for e in events:
            if e["type"] == "prediction":
                self._predicted(e, t)
        if learner_alive is not None:
            self.gate.update(t, self._stale(t, learner_alive))
        return [self._reject(c, frame, t) for c in self.schedule.tick(t)]

    def _predicted(self, e: Mapping[str, Any], t: float) -> None:
        model = int(e["model"] or 0)
        if model != self._model:
            self._model, self._model_since = model, t
        d = self.decider.decide(e["track"], float(e["p_remove"]), model)
        self.stats.decided += 1
        self._decisions[d.track] = d
        _bound(self._decisions)
        _bound(self._tracks)
        tr = self._tracks.pop(d.track, None)
        if self.on_decision is not None:
            self.on_decision(d, tr)
        if d.audited:
            self.stats.audited += 1
        if tr is not None:
            if d.fire:
                self.schedule.add(tr.id, tr.mark_cm, tr.across_cm, tr.radius_cm,
                                  mark_t=tr.mark_t, mark_from_t_cm=tr.mark_from_t_cm)
            else:  # kept or audited: no pulse may blow it off (schedule.py)
                self.schedule.keep(tr.id, tr.mark_cm, tr.across_cm, tr.radius_cm,
                                   mark_t=tr.mark_t, mark_from_t_cm=tr.mark_from_t_cm)

    def _stale(self, t: float, learner_alive: bool) -> str | None:
        if not learner_alive:
            return "learner process not running"
        if self._model == 0:
            return "no model yet"
        if t - self._model_since > self.cfg.jets.stale_model_s:
            return f"no new model for {t - self._model_since:.0f} s"
        return None

    def _reject(self, c: Commit, frame: int, t: float) -> RejectEvent:
        self._commits[c.track] = c
        _bound(self._commits)
        d = self._decisions.get(c.track)
        if d is not None:
            d.fired = True
        self.stats.fired += 1
        return {"type": "reject", "track": c.track, "lane": c.lanes[0], "lanes": c.lanes,
                "t_fire": round(c.on_s, 4), "ms": round(c.ms, 2), "frame": frame,
                "t": round(t, 4)}

    def on_label(self, track: int, removed: bool, t: float) -> bool:
        """The worker's verdict on one object; True if it may become a training label."""
        self.stats.labels += 1
        self._tracks.pop(track, None)
        d = self._decisions.pop(track, None)
        commit = self._commits.pop(track, None)
        fired = d is not None and d.fired
        miss = self.physical and fired and not removed
        self.outcomes[track] = JetOutcome(
            fired=fired, audited=d is not None and d.audited, jet_miss=miss,
            lane=None if commit is None else commit.lanes[0],
            planned_on_s=None if commit is None else round(commit.on_s, 4),
            p_remove=float("nan") if d is None else d.p_remove)
        _bound(self.outcomes)  # live pops each for its audit row; replay never reads them
        if self.physical and fired:
            if removed:
                self.stats.jetted += 1
                return False
            self.stats.jet_misses += 1
            log.warning("jet miss: object %d fired at yet seen at the posterior view", track,
                        extra={"TRACK": track, "JETS": "miss"})
            return True
        if removed:
            self.stats.worker_picks += 1
        if d is not None and d.model > 0:
            self.gate.judge(d.remove, removed)
            self.gate.update(t, self.gate.stale)
        return True

    def flush(self) -> None:
        self.schedule.drop()

    def status(self) -> str:
        b = self.gate.bounds()
        s = self.stats
        state = "open" if self.gate.open else "closed"
        if self.gate.stale:
            state += f" ({self.gate.stale})"
        return (f"jets {self.cfg.jets.mode}, gate {state}: {b.describe()}; fired {s.fired}, "
                f"audited {s.audited}, jet misses {s.jet_misses}, worker picks {s.worker_picks}")


def _bound(pending: dict[int, Any]) -> None:
    while len(pending) > PENDING_MAX:
        del pending[next(iter(pending))]  # the oldest (dicts keep insertion order)
