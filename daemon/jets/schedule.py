"""The jet schedule: written in belt travel, converted to a clock at the last moment.

Each object to fire at has a target on the odometer: its mark (the odometer when it crossed the
anterior view centre) plus `distance_cm`. Every tick re-plans its arrival from the current speed
estimate (timebase.Clocks.run_at_belt), so a speed change moves the pulse. The pulse is committed
(handed to the outputs, or written as a reject in replay) once its on-edge is within `commit_s`:
the later, the fresher the speed it uses, but the writer needs it ahead of time. Live, "within"
is by the real clock, not the frame's stamp: a frame is processed after its stamp (the camera's
latency, the pipeline's work; up to 100 ms on the loaded twin), and a pulse judged due by the
stamp alone reached the writer after its on-edge. The on-edge is

    arrival - valve_response - width / 2

so that the air, once the valve has opened, is centred on the object's centre. The bus latency
is not subtracted here: the I/O writer already sends each edge half its measured round trip early
(docs/io.md, "Time base").

Not fired blind: no commit while the belt runs slower than `min_speed_cm_s` or while the speed has
gone unmeasured for `SPEED_FRESH_S` (an unseen stop); if the on-edge passes meanwhile, the object
is skipped and counted. One commit per object, then it leaves the schedule.

No spill onto what the daemon decided to keep. The objects decided but not to be fired at (the
model keeps them, or they are held back for audit) are remembered until they have passed the
jet. While the air of a lane is on, the belt passing the jet line is the stretch of v * width
centred on the target; a kept neighbour is in its way when its core (the middle half of its
diameter, the part `lanes_for` tests) lies in front of that lane and overlaps that stretch.
Then:
- in a lane that does not hold the target's centre (the second lane of an object spanning two),
  that lane is not fired: the target is still struck from its own lane, and a neighbour
  blown off costs more than an off-centre strike (an audited object so removed would bias the
  precision the gate measures);
- in the target's own lane, the air is trimmed to end before (or start after) the neighbour's
  core; if what is left does not hold the target's centre or is shorter than `pulse_min_ms`,
  the object is not fired at and is counted `spared`: the worker takes it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from daemon.config import JetsConfig
from daemon.jets.geometry import CORE, lanes_for, pulse_ms
from daemon.timebase import Clocks

SPEED_FRESH_S = 2.0  # a speed estimate older than this may hide a stop
KEPT_MAX = 1000  # kept objects remembered at most (far more than lie between view and jet)


@dataclass
class Plan:
    track: int
    target_cm: float  # odometer reading at which the object's centre meets the jet line
    radius_cm: float
    lanes: list[int]
    across_cm: float = 0.0
    # Where the mark was read (TrackSummary.mark_t, mark_from_t_cm): the target follows the
    # odometer's corrections at that time. None: the target stands.
    mark_t: float | None = None
    mark_from_t_cm: float = 0.0
    on_s: float | None = None  # latest planned on-edge, run seconds
    ms: float = 0.0
    fire_lanes: list[int] = field(default_factory=list)  # lanes clear of kept neighbours


@dataclass
class Kept:
    """An object decided, not to be fired at: a pulse must not blow it off."""

    target_cm: float  # odometer reading at which its centre meets the jet line
    radius_cm: float
    lanes: frozenset[int]  # lanes its core lies in front of
    mark_t: float | None = None  # as Plan's
    mark_from_t_cm: float = 0.0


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
    spared: int = 0  # not fired: a kept neighbour in its own lane left no air for it
    trimmed: int = 0  # fired with its air shortened to the gap before/after a kept neighbour
    lanes_dropped: int = 0  # fired without a second lane that held a kept neighbour


@dataclass
class Schedule:
    cfg: JetsConfig
    clocks: Clocks
    valve_s: float
    fire: Callable[[Commit], None] | None = None  # live: to the outputs
    plans: dict[int, Plan] = field(default_factory=dict)
    kept: dict[int, Kept] = field(default_factory=dict)
    stats: ScheduleStats = field(default_factory=ScheduleStats)

    def add(self, track: int, mark_cm: float, across_cm: float, radius_cm: float, *,
            mark_t: float | None = None, mark_from_t_cm: float = 0.0) -> bool:
        """mark_t, mark_from_t_cm: where the mark was read (TrackSummary's), so that the target
        follows a correction of the odometer at that time; without them it stands."""
        lanes = lanes_for(across_cm, radius_cm, self.cfg.lanes)
        if not lanes:
            self.stats.no_lane += 1
            return False
        if track not in self.plans:  # at most one pulse per object
            self.plans[track] = Plan(track, mark_cm + self.cfg.distance_cm, radius_cm, lanes,
                                     across_cm, mark_t=mark_t, mark_from_t_cm=mark_from_t_cm)
        return True

    def keep(self, track: int, mark_cm: float, across_cm: float, radius_cm: float, *,
             mark_t: float | None = None, mark_from_t_cm: float = 0.0) -> None:
        """An object decided not to be fired at: no pulse may spill onto it."""
        lanes = frozenset(lanes_for(across_cm, radius_cm, self.cfg.lanes))
        if lanes:
            self.kept[track] = Kept(mark_cm + self.cfg.distance_cm, radius_cm, lanes,
                                    mark_t, mark_from_t_cm)
            while len(self.kept) > KEPT_MAX:
                del self.kept[next(iter(self.kept))]  # the oldest

    def _retarget(self) -> None:
        """Move each target by the odometer's correction at its mark's time: a held run the
        odometer confirmed and integrated again (BeltMotion) moved the readings of those ticks
        and all after them, and a mark read from them moves with them, or the pulse would be
        planned on a reading the odometer no longer holds."""
        belt = self.clocks.belt
        oldest = belt.oldest_t
        marked: list[Plan | Kept] = [*self.plans.values(), *self.kept.values()]
        for o in marked:
            if o.mark_t is not None and o.mark_t >= oldest:
                o.target_cm = belt.odometer(o.mark_t) + o.mark_from_t_cm + self.cfg.distance_cm

    def tick(self, now_s: float) -> list[Commit]:
        """Re-plan every pending object at run time now_s; commit those that are due."""
        out = []
        self._retarget()
        real_s = self.clocks.run_now(now_s)  # live: the real clock, at least the frame's stamp
        belt = self.clocks.belt
        measured = belt.measured_t is not None and now_s - belt.measured_t <= SPEED_FRESH_S
        now_cm = self.clocks.belt_cm(now_s)
        for track in [k for k, o in self.kept.items() if o.target_cm + o.radius_cm < now_cm]:
            del self.kept[track]  # past the jet
        for track in list(self.plans):
            plan = self.plans[track]
            arrival = self.clocks.run_at_belt(plan.target_cm, now_s, self.cfg.min_speed_cm_s)
            if arrival is None or not measured:
                if self.clocks.belt_cm(now_s) >= plan.target_cm:
                    del self.plans[track]  # it may have passed the jet unseen: not fired blind
                    self.stats.blind += 1
                continue
            speed = belt.speed_at(arrival)
            plan.ms = pulse_ms(self.cfg, plan.radius_cm, speed)
            plan.on_s = arrival - self.valve_s - plan.ms / 2000.0
            if not self._clear(plan, speed, arrival):
                del self.plans[track]
                self.stats.spared += 1
                continue
            if plan.on_s < real_s:  # live, by the real clock: its on-edge has passed
                del self.plans[track]
                self.stats.late += 1
            elif plan.on_s - real_s <= self.cfg.commit_s:
                del self.plans[track]
                commit = Commit(track, plan.fire_lanes, plan.on_s, plan.ms, now_s)
                self.stats.committed += 1
                self.stats.lanes_dropped += int(len(plan.fire_lanes) < len(plan.lanes))
                full = pulse_ms(self.cfg, plan.radius_cm, speed)
                self.stats.trimmed += int(plan.ms < full - 1e-9)
                if self.fire is not None:
                    self.fire(commit)
                out.append(commit)
        return out

    def _clear(self, plan: Plan, speed: float, arrival: float) -> bool:
        """Keep the air off kept neighbours (the module's docstring): set plan.fire_lanes and
        trim plan.on_s / plan.ms. False when no air can reach the target without one."""
        plan.fire_lanes = list(plan.lanes)
        half = speed * plan.ms / 2000.0  # belt cm passing the jet either side of the centre
        lo, hi = plan.target_cm - half, plan.target_cm + half
        in_way = [k for k in self.kept.values()
                  if k.target_cm - CORE * k.radius_cm < hi and lo < k.target_cm + CORE * k.radius_cm
                  and not k.lanes.isdisjoint(plan.lanes)]
        if not in_way:
            return True
        own = {ln.io_lane for ln in self.cfg.lanes if ln.from_cm <= plan.across_cm < ln.to_cm}
        own = own & set(plan.lanes) or set(plan.lanes)  # a centre in a gap: every lane is its own
        for k in in_way:
            if k.lanes.isdisjoint(own):
                continue
            if k.target_cm >= plan.target_cm:  # it follows: the air ends before its core
                hi = min(hi, k.target_cm - CORE * k.radius_cm)
            else:
                lo = max(lo, k.target_cm + CORE * k.radius_cm)
        if not lo < plan.target_cm < hi:
            return False
        # A second lane fires only if nothing kept is in front of it during the (trimmed) air.
        plan.fire_lanes = [ln for ln in plan.lanes if ln in own or not any(
            ln in k.lanes and k.target_cm - CORE * k.radius_cm < hi
            and lo < k.target_cm + CORE * k.radius_cm for k in in_way)]
        ms = 1000.0 * (hi - lo) / max(speed, 1e-6)
        if ms < self.cfg.pulse_min_ms - 1e-9:
            return False
        plan.on_s = arrival + (lo - plan.target_cm) / max(speed, 1e-6) - self.valve_s
        plan.ms = ms
        return True

    def drop(self) -> int:
        """End of run: what is still planned is not fired."""
        n = len(self.plans)
        self.plans.clear()
        return n
