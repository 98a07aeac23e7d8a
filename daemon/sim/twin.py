"""The jets' closed-loop twin, without cameras: the simulator's belt and produce, played in real
time against the jet schedule and a simulated I/O module (a real pymodbus server), and the
truth of which pulse hit what.

The belt, objects and worker come from `scenario.plan` (the same ones `vegbot simulate` renders).
The perception side is replaced by what a perfect tracker would report: each object's mark (the
odometer when its centre crossed the anterior view centre), lateral position and radius, handed
over when its centre leaves the anterior view, and every tick's true belt travel over the frame
(as a velocity sample, what a tracker measures). What is then
exercised for real is everything after perception: decisions, the belt-travel schedule, the time
bases, the I/O process and the Modbus writes.

Hit rule: the valve is the coil delayed by `valve_s`; an object is hit when the air of a lane
whose span holds its centre is on at the moment its centre crosses the jet line. The coil's
edges are taken from the module's own edge log (`SimIoDevice.edges()`), i.e. what the valve
input sees. Rendering both cameras from a scene that loses jetted objects (the full loop with
learning) is not built yet.
"""

from __future__ import annotations

import bisect
import statistics
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from daemon.config import Config, JetLane
from daemon.jets.schedule import Commit
from daemon.jets.stage import DEFAULT_VALVE_MS, JetStage
from daemon.sim.layout import circle
from daemon.sim.scenario import SimOptions, plan
from daemon.timebase import Clocks
from daemon.vision.belt import BeltMotion
from daemon.vision.track import TrackSummary


@dataclass(frozen=True)
class TwinObject:
    id: int
    target: bool  # what the task wants
    worker_removes: bool  # what the worker would do if the object reached them
    mark_cm: float  # belt travel when its centre crossed the anterior view centre
    across_cm: float
    radius_cm: float


@dataclass(frozen=True)
class Hit:
    object_id: int
    lane: int
    on_s: float  # coil on-edge, seconds from the twin's start
    error_ms: float  # on-edge minus the ideal on-edge for this pulse's width


class TwinWorld:
    def __init__(self, opts: SimOptions) -> None:
        p = plan(opts)
        g = p.geometry
        self.fps = opts.fps
        self.geometry = g
        self.speed = np.asarray(p.belt.speed_cm_s, dtype=float)
        self.travel = np.asarray(p.belt.travel_cm, dtype=float)
        self.objects: list[TwinObject] = []
        for o in p.objects:
            cx, cy, r = circle(o.look, -o.u_px, o.y_px, g.px_per_cm)
            self.objects.append(TwinObject(
                id=o.id, target=p.outcomes[o.id].target, worker_removes=p.outcomes[o.id].removed,
                mark_cm=-cx / g.px_per_cm, across_cm=(cy - g.height / 2) / g.px_per_cm,
                radius_cm=r / g.px_per_cm))
        self.objects.sort(key=lambda o: o.mark_cm)
        self.half_view_cm = g.width / 2 / g.px_per_cm

    @property
    def ticks(self) -> int:
        return len(self.speed)

    def time_at(self, travel_cm: float) -> float | None:
        """Seconds from the start at which the belt has travelled travel_cm (None: not in the
        run); linear between ticks."""
        i = bisect.bisect_left(self.travel, travel_cm)
        if i == 0:
            return 0.0 if travel_cm <= self.travel[0] else None
        if i >= len(self.travel):
            return None
        t0, t1 = self.travel[i - 1], self.travel[i]
        return (i - 1 + (travel_cm - t0) / (t1 - t0)) / self.fps

    def leaves_view(self, o: TwinObject) -> float:
        """Travel at which its track ends: the whole object out of the anterior view."""
        return o.mark_cm + self.half_view_cm + o.radius_cm


def pulses_from_edges(edges: list[tuple[float, int, bool]], base: float,
                      coils: tuple[int, ...]) -> list[tuple[int, float, float]]:
    """The module's coil edges (monotonic times) as pulses (lane, on, off), in seconds from
    base; lane i is the io lane whose coil is coils[i]."""
    pulses: list[tuple[int, float, float]] = []
    open_at: dict[int, float] = {}
    lane_of = {c: i for i, c in enumerate(coils)}
    for t, coil, value in edges:
        lane = lane_of.get(coil)
        if lane is None:
            continue
        if value:
            open_at.setdefault(lane, t - base)
        elif lane in open_at:
            pulses.append((lane, open_at.pop(lane), t - base))
    return pulses


def judge(world: TwinWorld, edges: list[tuple[float, int, bool]], base: float,
          distance_cm: float, lanes: tuple[JetLane, ...], coils: tuple[int, ...],
          valve_s: float) -> tuple[list[Hit], set[int]]:
    """Pulses from the module's edge log (monotonic times; base = the twin's t = 0) against the
    objects' jet-line crossings. Returns the hits and the objects hit."""
    pulses = pulses_from_edges(edges, base, coils)
    hits: list[Hit] = []
    hit_ids: set[int] = set()
    for o in world.objects:
        cross = world.time_at(o.mark_cm + distance_cm)
        if cross is None:
            continue
        spans = [ln.io_lane for ln in lanes if ln.from_cm <= o.across_cm < ln.to_cm]
        for lane, on, off in pulses:
            if lane in spans and on + valve_s <= cross <= off + valve_s:
                ideal = cross - valve_s - (off - on) / 2
                hits.append(Hit(o.id, lane, on, 1000 * (on - ideal)))
                hit_ids.add(o.id)
                break
    return hits, hit_ids


@dataclass
class TwinResult:
    objects: int = 0  # objects whose jet crossing falls inside the run
    targets: int = 0
    committed: int = 0  # pulses handed to the outputs
    fired: int = 0  # objects fired at whose crossing falls inside the run
    fired_hit: int = 0  # of those, hit
    targets_hit: int = 0
    non_targets_hit: int = 0
    late: int = 0
    blind: int = 0
    spared: int = 0  # not fired: a kept neighbour was in the air's way (jets/schedule.py)
    audited: int = 0  # targets left to the worker on purpose (the audit fraction)
    errors_ms: list[float] = field(default_factory=list)
    planned_ms: list[float] = field(default_factory=list)  # planned on-edge minus ideal

    def lines(self) -> list[str]:
        e = sorted(abs(x) for x in self.errors_ms)
        q = (lambda f: e[min(len(e) - 1, int(f * len(e)))]) if e else (lambda f: float("nan"))
        med = statistics.median(self.errors_ms) if self.errors_ms else float("nan")
        pm = statistics.median(self.planned_ms) if self.planned_ms else float("nan")
        pmax = max((abs(x) for x in self.planned_ms), default=float("nan"))
        return [
            f"twin          {self.objects} objects crossed the jet line, {self.targets} targets",
            f"pulses        {self.committed} committed, {self.late} too late, {self.blind} "
            f"withheld (belt motion unknown), {self.spared} spared (a kept neighbour in the way)",
            f"hits          {self.fired_hit} of {self.fired} objects fired at "
            f"({100 * self.fired_hit / max(self.fired, 1):.1f} %"
            + (f"; {self.committed - self.fired} more cross the jet after the run ends"
               if self.committed > self.fired else "") + "); targets removed "
            f"{self.targets_hit} of {self.targets} "
            f"({100 * self.targets_hit / max(self.targets, 1):.1f} %; {self.audited} held back "
            f"for audit: {self.targets_hit} of {self.targets - self.audited} others); "
            "non-targets hit "
            f"{self.non_targets_hit} of {self.objects - self.targets}",
            f"fire time     on-edge minus ideal: median {med:+.2f} ms, |error| p50 {q(0.5):.2f} ms"
            f", p99 {q(0.99):.2f} ms, max {q(1.0):.2f} ms",
            f"  of which    the plan (schedule vs ideal): median {pm:+.2f} ms, |error| max "
            f"{pmax:.2f} ms; the rest is I/O delivery (module's edge vs asked-for time)",
        ]


def run_twin(opts: SimOptions, cfg: Config) -> TwinResult:
    """Play the belt in real time; each object's decision is the task's truth (a perfect model,
    so only the jets' mechanics are measured) and the jets run in cfg.jets.mode = "active"."""
    from firmware_io.config import parse_io_config
    from firmware_io.outputs import open_outputs

    world = TwinWorld(opts)
    io = cfg.io if cfg.io is not None else parse_io_config({"backend": "sim"})
    outputs = open_outputs(io)
    try:
        device = getattr(outputs, "device", None)
        if not outputs.wait_ready(5.0) or device is None:
            raise RuntimeError("simulated I/O module not ready")
        belt = BeltMotion(cfg.belt.speed_cm_s)
        clocks = Clocks(world.fps, belt)
        stage = JetStage(cfg, clocks)
        out_ref: Any = outputs
        fired: set[int] = set()
        plans: dict[int, Commit] = {}

        def fire(c: Commit) -> None:
            fired.add(c.track)
            plans[c.track] = c
            for lane in c.lanes:
                out_ref.pulse(lane, c.ms, at=clocks.io_s(c.on_s))

        stage.attach(fire)
        queue = sorted(world.objects, key=world.leaves_view)
        base = time.monotonic() + 0.2
        clocks.io_base = base
        clocks.wall = time.monotonic  # as LiveJets.start
        nxt = 0
        for k in range(world.ticks):
            t = k / world.fps
            delay = base + t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            # What a tracker measures: the belt's travel over the frame that ends now.
            moved = world.travel[k] - world.travel[k - 1] if k else world.speed[0] / world.fps
            belt.advance(t, [float(moved) * world.fps])
            events = []
            while nxt < len(queue) and world.leaves_view(queue[nxt]) <= world.travel[k]:
                o = queue[nxt]
                nxt += 1
                # The tracker measures the mark on the daemon's own odometer, so the speed
                # estimate's long-run drift cancels between mark and jet, as it does live.
                t_mark = world.time_at(o.mark_cm)
                mark = belt.odometer(t_mark) if t_mark is not None else o.mark_cm
                stage.on_track(TrackSummary(o.id, "anterior", k, k, t, t, mark,
                                            o.across_cm, o.radius_cm, (0.0, 0.0, 0.0), 10, ()))
                events.append({"type": "prediction", "track": o.id,
                               "p_remove": 1.0 if o.target else 0.0, "model": 1})
            stage.step(events, k, t, True)
        outputs.wait_idle(2.0)
        edges = device.edges()
    finally:
        outputs.close()
    valve_s = (io.valve_response_ms if io is not None else DEFAULT_VALVE_MS) / 1000
    hits, hit_ids = judge(world, edges, base, cfg.jets.distance_cm, cfg.jets.lanes, io.lanes,
                          valve_s)
    r = TwinResult(committed=stage.schedule.stats.committed, late=stage.schedule.stats.late,
                   blind=stage.schedule.stats.blind, spared=stage.schedule.stats.spared,
                   audited=stage.stats.audited,
                   errors_ms=[h.error_ms for h in hits])
    end = world.travel[-1]
    for o in world.objects:
        if o.mark_cm + cfg.jets.distance_cm > end or world.leaves_view(o) < 0:
            continue
        r.objects += 1
        r.targets += o.target
        r.targets_hit += o.target and o.id in hit_ids
        r.non_targets_hit += (not o.target) and o.id in hit_ids
        r.fired += o.id in fired
        r.fired_hit += o.id in fired and o.id in hit_ids
        c = plans.get(o.id)
        cross = world.time_at(o.mark_cm + cfg.jets.distance_cm)
        if c is not None and cross is not None:
            r.planned_ms.append(1000 * (c.on_s - (cross - valve_s - c.ms / 2000)))
    return r
