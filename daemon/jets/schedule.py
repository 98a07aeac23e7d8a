"""The jet schedule: written in belt travel, converted to a clock at the last moment.

Each object to fire at has a target on the odometer: its mark (the odometer when it crossed the
anterior view centre) plus `distance_cm`. Every tick re-plans its arrival from the current speed
estimate (timebase.Clocks.run_at_belt), so a speed change moves the pulse. The pulse is committed
(handed to the outputs, or written as a reject in replay) once its on-edge is within `commit_s`:
the later, the fresher the speed it uses, but the writer needs it ahead of time. The on-edge is

    arrival - valve_response - width / 2

so that the air, once the valve has opened, is centred on the object's centre. The bus latency
is not subtracted here: the I/O writer already sends each edge half its measured round trip early
(docs/io.md, "Time base").

Not fired blind: no commit while the belt runs slower than `min_speed_cm_s` or while the speed has
gone unmeasured for `SPEED_FRESH_S` (an unseen stop); if the on-edge passes meanwhile, the object
is skipped and counted. One commit per object, then it leaves the schedule."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from daemon.config import JetsConfig
from daemon.jets.geometry import lanes_for, pulse_ms
from daemon.timebase import Clocks

SPEED_FRESH_S = 2.0  # a speed estimate older than this may hide a stop


@dataclass
class Plan:
    track: int
    target_cm: float  # odometer reading at which the object's centre meets the jet line
    radius_cm: float
    lanes: list[int]
    on_s: float | None = None  # latest planned on-edge, run seconds
    ms: float = 0.0


@dataclass(frozen=True)
class Commit:
    track: int
    lanes: list[int]
    on_s: float  # run seconds: when the coil goes on
    ms: float
    at_s: float  # run seconds when it was committed


@dataclass
class ScheduleStats:
    committed: int = 0
    late: int = 0  # on-edge passed before it could be committed (late decision)
    blind: int = 0  # on-edge passed while the belt's motion was unknown (stopped, unmeasured)
    no_lane: int = 0  # the object was outside every lane


@dataclass
class Schedule:
    cfg: JetsConfig
    clocks: Clocks
    valve_s: float
    fire: Callable[[Commit], None] | None = None  # live: to the outputs
    plans: dict[int, Plan] = field(default_factory=dict)
    stats: ScheduleStats = field(default_factory=ScheduleStats)

    def add(self, track: int, mark_cm: float, across_cm: float, radius_cm: float) -> bool:
        lanes = lanes_for(across_cm, radius_cm, self.cfg.lanes)
        if not lanes:
            self.stats.no_lane += 1
            return False
        if track not in self.plans:  # at most one pulse per object
            self.plans[track] = Plan(track, mark_cm + self.cfg.distance_cm, radius_cm, lanes)
        return True

    def tick(self, now_s: float) -> list[Commit]:
        """Re-plan every pending object at run time now_s; commit those that are due."""
        out = []
        belt = self.clocks.belt
        measured = belt.measured_t is not None and now_s - belt.measured_t <= SPEED_FRESH_S
        for track in list(self.plans):
            plan = self.plans[track]
            arrival = self.clocks.run_at_belt(plan.target_cm, now_s, self.cfg.min_speed_cm_s)
            if arrival is None or not measured:
                if self.clocks.belt_cm(now_s) >= plan.target_cm:
                    del self.plans[track]  # it may have passed the jet unseen: not fired blind
                    self.stats.blind += 1
                continue
            plan.ms = pulse_ms(self.cfg, plan.radius_cm, belt.speed_at(arrival))
            plan.on_s = arrival - self.valve_s - plan.ms / 2000.0
            if plan.on_s < now_s:
                del self.plans[track]
                self.stats.late += 1
            elif plan.on_s - now_s <= self.cfg.commit_s:
                del self.plans[track]
                commit = Commit(track, plan.lanes, plan.on_s, plan.ms, now_s)
                self.stats.committed += 1
                if self.fire is not None:
                    self.fire(commit)
                out.append(commit)
        return out

    def drop(self) -> int:
        """End of run: what is still planned is not fired."""
        n = len(self.plans)
        self.plans.clear()
        return n
