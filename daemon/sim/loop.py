"""The closed-loop twin with both cameras: a simulated belt rendered live for the whole pipeline
(detect, track, observe, learner, ONNX inference, trust gate, schedule), whose jets really remove
what they hit.

The belt, produce and worker are the simulator's (`scenario.plan`, the same `vegbot simulate`
renders), played in real time: tick k is shown at run time k / fps, and a loop that falls behind
skips ticks as a camera whose reader is late loses frames. The jets are the daemon's own
(`LiveJets`: the I/O process writes Modbus coils of a simulated module, a real pymodbus server in
this process). Each tick, every object whose centre crossed the jet line since the last tick is
hit if the air of a lane whose span holds its centre was on at that moment (the coil delayed by
the valve response; the coil's edges are the module's own log, what a valve's input sees). A hit
object leaves the belt there: neither the worker nor the posterior camera ever sees it. What the
jets missed goes on to the worker, who takes what the task wants (erring at `worker_error`).

The worker's task can change while the twin runs (`change_to`): objects that reach the worker
after the change are judged by the new task, as when a person at the belt is told to pick
something else.

The truth kept: every object (target, jetted, worker's pick, when it crossed the jet line and
the worker), every pulse (which object it hit, its on-edge error against the ideal moment), the
decision the daemon made for each object it tracked, and the gate's opens and closes.
"""

from __future__ import annotations

import bisect
import logging
import math
import statistics
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from daemon.config import Config, parse_config
from daemon.jets.decide import Decision
from daemon.jets.live import LiveJets, open_jet_outputs
from daemon.jets.schedule import Commit
from daemon.jets.stage import JetStats
from daemon.runtime.pipeline import CAMERAS, build_pipeline
from daemon.sim.layout import Placed, circle
from daemon.sim.module_host import ModuleHost
from daemon.sim.render import CameraRenderer, Scene
from daemon.sim.scenario import _BELT, _CAMERA, SimOptions, _rng, plan
from daemon.sim.surface import BeltStrip
from daemon.sim.twin import pulses_from_edges
from daemon.sources.source import Frame
from daemon.vision.track import TrackSummary

log = logging.getLogger("vegbot.twin")


@dataclass(frozen=True)
class LoopOptions:
    """Defaults keep it affordable on two shared cores: 320 x 240 frames at 6 px/cm and 15 fps
    (the belt moves 3.3 cm a frame at 50 cm/s), four jet lanes across the belt. The views are
    150 cm apart, the worker half way, the jets at 70 cm: an object's track ends once it has
    left the anterior view (27 cm plus its radius), and its prediction, decision and the
    pulse's commit (`commit_s` ahead) must all come in the ~0.8 s before it reaches the jet
    (at 55 cm, ~0.5 s, a loaded machine's inference was too late for one target in four)."""

    minutes: float = 10.0  # the most belt time; the story may end sooner
    seed: int = 0
    task: int = 1  # the worker's first task (kind 1..7, or 0: bruised produce)
    worker_error: float = 0.02
    change_to: int | None = 2  # the worker's task after the change; None: no change
    change_after_open_s: float = 90.0  # the change comes this long after the gate first opens
    end_after_s: float = 20.0  # the story ends this long after the gate closes on the change
    speed_changes: bool = False  # the simulator's belt: 30-70 cm/s with ramps, and full stops
    fps: float = 15.0
    px_per_cm: float = 6.0
    width: int = 320
    height: int = 240
    distance_cm: float = 150.0
    jet_cm: float = 70.0
    audit_fraction: float = 0.1
    # SCHED_FIFO for the I/O writer, as systemd/vegbot.service grants it (LimitRTPRIO=10) and
    # the example config asks (io.realtime_priority = 10); the simulated module's process above
    # it, standing in for hardware with its own CPU. 0: the normal scheduler. Where the system
    # refuses them, the twin says so in one line and runs without (run_loop).
    realtime_priority: int = 10
    module_priority: int = 20
    mode: str = "assist"  # [jets] mode; "active" fires at every p_remove >= threshold
    threshold: float = 0.5  # [learn] threshold


@dataclass
class LoopObject:
    id: int
    mark_cm: float  # world travel when its centre crossed the anterior view centre
    across_cm: float
    radius_cm: float
    worker_px: float  # world travel (px) at which it reaches the worker
    jet_t: float | None = None  # when its centre crossed the jet line (None: not in the run)
    jetted: bool = False


@dataclass(frozen=True)
class PulseHit:
    object_id: int | None  # None: the air hit nothing
    lane: int
    on_s: float
    error_ms: float | None  # on-edge minus the ideal on-edge for this pulse's width


@dataclass
class GateEvent:
    t: float
    opened: bool
    decided: int  # objects decided so far
    judged: int  # objects judged so far
    why: str


@dataclass
class LoopResult:
    opts: LoopOptions
    seconds: float = 0.0  # belt time run
    ticks: int = 0
    skipped: int = 0  # ticks the loop was too late to render
    objects: list[LoopObject] = field(default_factory=list)
    targets: dict[int, bool] = field(default_factory=dict)  # by the task in force at the worker
    worker_removed: dict[int, bool] = field(default_factory=dict)  # if it reached the worker
    worker_t: dict[int, float] = field(default_factory=dict)
    decisions: dict[int, tuple[Decision, int | None]] = field(default_factory=dict)  # track id
    fired: dict[int, int | None] = field(default_factory=dict)  # track fired at -> object
    pulses: list[PulseHit] = field(default_factory=list)
    gate: list[GateEvent] = field(default_factory=list)
    change_t: float | None = None
    change_judged: int = 0
    summary: list[str] = field(default_factory=list)
    jet_stats: JetStats | None = None  # the daemon's own count (fired, jetted, jet misses ...)
    late: int = 0  # decisions to fire whose on-edge had passed before they could be committed
    blind: int = 0
    spared: int = 0  # decisions to fire not fired: a kept neighbour in the air's way
    commits: list[Commit] = field(default_factory=list)
    # How long before its on-edge (monotonic clock) each commit reached the outputs, by track:
    # under the writer's lead (half a Modbus round trip) the edge can only be late.
    commit_lead_ms: dict[int, float] = field(default_factory=dict)
    track_marks: dict[int, float] = field(default_factory=dict)  # the daemon's mark (odometer)
    odo: list[float] = field(default_factory=list)  # the daemon's odometer at each drawn tick
    world: list[float] = field(default_factory=list)  # the world's travel then
    odo_t: list[float] = field(default_factory=list)  # that tick's run time

    @property
    def open_t(self) -> float | None:
        return next((g.t for g in self.gate if g.opened), None)

    @property
    def close_after_change(self) -> GateEvent | None:
        if self.change_t is None:
            return None
        return next((g for g in self.gate if not g.opened and g.t >= self.change_t), None)

    def report(self) -> list[str]:
        return report(self)


class LoopScene(Scene):
    """The simulator's scene, with objects the jets took gone from the belt past the jet line."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.jetted: dict[int, float] = {}  # object id -> travel (px) from which it is gone

    def placement(self, o: Placed, travel_px: float) -> Any:
        gone = self.jetted.get(o.id)
        if gone is not None and travel_px >= gone:
            return None
        return super().placement(o, travel_px)


def realtime_refused(prio: int) -> str | None:
    """Why SCHED_FIFO at prio is refused here (None: granted, or prio 0). Asked from a thread
    of its own, which ends: nothing else in this process changes scheduler."""
    if prio <= 0:
        return None
    from firmware_io.writer import set_realtime

    why: list[str | None] = []
    probe = threading.Thread(target=lambda: why.append(set_realtime(prio)),
                             name="vegbot-rt-probe")
    probe.start()
    probe.join()
    return why[0] if why else "the probe thread failed"


def loop_config(opts: LoopOptions, roi: tuple[int, int, int, int], port: int) -> Config:
    x0, y0, x1, y1 = roi
    cam = {"source": "-", "roi": [x0, y0, x1, y1]}
    return parse_config({
        "belt": {"speed_cm_s": 50.0, "direction": "+x"},
        "cameras": {"fps": opts.fps, "distance_cm": opts.distance_cm,
                    "px_per_cm": opts.px_per_cm,
                    "anterior": dict(cam), "posterior": dict(cam)},
        "io": {"backend": "tcp", "host": "127.0.0.1", "port": port, "lanes": [0, 1, 2, 3],
               # The module shares two busy cores with the loop here; a real one has its own.
               "timeout_ms": 250,
               "realtime_priority": opts.realtime_priority},
        "learn": {"threshold": opts.threshold},
        # Four lanes of 7.5 cm across the 30 cm belt (the outer ones reach past its edges).
        "jets": {"mode": opts.mode, "distance_cm": opts.jet_cm,
                 "lanes": [{"from_cm": a, "to_cm": b, "io_lane": i} for i, (a, b) in
                           enumerate(((-20.0, -7.5), (-7.5, 0.0), (0.0, 7.5), (7.5, 20.0)))],
                 "audit_fraction": opts.audit_fraction},
    })


def run_loop(opts: LoopOptions, state_dir: Path,
             say: Callable[[str], None] | None = None, say_every_s: float = 30.0) -> LoopResult:
    """Run the story: learn with the gate closed, let the jets take over once it opens, change
    the worker's task `change_after_open_s` later and run until the gate has closed again."""
    import cv2

    cv2.setNumThreads(1)  # as live: a whole frame interval per frame is enough
    sim = SimOptions(minutes=opts.minutes, seed=opts.seed, task=opts.task, fps=opts.fps,
                     worker_error=opts.worker_error, px_per_cm=opts.px_per_cm,
                     width=opts.width, height=opts.height, distance_cm=opts.distance_cm,
                     speed_changes=opts.speed_changes)
    # Each asked for on its own: under LimitRTPRIO=10 the module's 20 is refused while the
    # writer's 10, what a packhouse unit runs with, is granted.
    def refused(prio: int, who: str) -> bool:
        why = realtime_refused(prio)
        if why is not None:
            (say or log.warning)(f"real-time priority {prio} refused for {who} ({why}): it runs "
                                 "at the normal scheduler, so pulse edges may come late while "
                                 "the machine is busy")
        return why is not None

    if refused(opts.realtime_priority, "the I/O writer"):
        opts = replace(opts, realtime_priority=0)
    if refused(opts.module_priority, "the simulated module"):
        opts = replace(opts, module_priority=0)
    p = plan(sim)
    later = plan(replace(sim, task=opts.change_to)).outcomes if opts.change_to is not None \
        else None
    device = ModuleHost(coils=8, priority=opts.module_priority)
    try:
        return _run(opts, sim, state_dir, say, say_every_s, device, p, later)
    finally:
        device.close()


def _run(opts: LoopOptions, sim: SimOptions, state_dir: Path, say: Callable[[str], None] | None,
         say_every_s: float, device: ModuleHost, p: Any, later: Any) -> LoopResult:
    g = p.geometry
    style = sim.look()
    scene = LoopScene(g, p.objects, dict(p.outcomes),
                      BeltStrip(g, _rng(opts.seed, _BELT), style.belt), style.shading,
                      style.max_radius_cm())
    renderers = {cam: CameraRenderer(cam, scene, _rng(opts.seed, _CAMERA[cam]), style, True)
                 for cam in CAMERAS}
    cfg = loop_config(opts, g.roi, device.port)
    assert cfg.io is not None
    valve_s = cfg.io.valve_response_ms / 1000
    ppc = g.px_per_cm
    objs: list[LoopObject] = []
    for pl in p.objects:
        cx, cy, r = circle(pl.look, -pl.u_px, pl.y_px, ppc)
        objs.append(LoopObject(pl.id, -cx / ppc, (cy - g.height / 2) / ppc, r / ppc,
                               pl.u_px + g.worker_px))
    objs.sort(key=lambda o: o.mark_cm)
    marks = [o.mark_cm for o in objs]
    travel_cm = np.asarray(p.belt.travel_cm, dtype=float)
    drawn_at = p.travel_subpx  # the cameras' (sub-pixel) travel
    ticks = p.belt.ticks
    res = LoopResult(opts, objects=objs)
    coil_of = {i: c for i, c in enumerate(cfg.io.lanes)}
    spans = [(ln.from_cm, ln.to_cm, ln.io_lane) for ln in cfg.jets.lanes]

    pipe = build_pipeline(cfg, state_dir, deterministic=False)
    outputs = open_jet_outputs(cfg)
    jets = LiveJets(pipe, outputs)
    handed = pipe.jets.schedule.fire
    assert handed is not None

    def timed(c: Commit) -> None:
        res.commits.append(c)
        res.commit_lead_ms[c.track] = 1000 * (pipe.clocks.io_s(c.on_s) - time.monotonic())
        handed(c)

    pipe.jets.fire = pipe.jets.schedule.fire = timed
    odo, world = res.odo, res.world  # the daemon's odometer at each drawn tick, the world's

    def to_world(mark: float) -> float:
        return float(np.interp(mark, odo, world)) if odo else mark

    def match(tr: TrackSummary | None) -> int | None:
        if tr is None:
            return None
        m = to_world(tr.mark_cm)
        i = bisect.bisect_left(marks, m)
        near = [o for o in objs[max(0, i - 6): i + 6] if abs(o.mark_cm - m) < max(3.0, o.radius_cm)]
        if not near:
            return None
        return min(near, key=lambda o: (o.mark_cm - m) ** 2 + (o.across_cm - tr.across_cm) ** 2).id

    def decided(d: Decision, tr: TrackSummary | None) -> None:
        res.decisions[d.track] = (d, match(tr))
        if tr is not None:
            res.track_marks[d.track] = tr.mark_cm

    pipe.jets.on_decision = decided

    def time_at(travel: float) -> float | None:
        i = int(np.searchsorted(travel_cm, travel))
        if i == 0 or i >= ticks:
            return None
        a, b = travel_cm[i - 1], travel_cm[i]
        return (i - 1 + (travel - a) / (b - a)) / opts.fps

    def air_on(lane: int, at: float, edges: list[tuple[float, int, bool]]) -> bool:
        coil = coil_of[lane]
        state = False
        for t_e, c, v in edges:
            if t_e > at:
                break
            if c == coil:
                state = v
        return state

    by_jet = sorted(objs, key=lambda o: o.mark_cm)  # the jet line is crossed in mark order
    nxt_jet = 0
    was_open = False
    opened_for = None
    close_seen_t = None
    last_say = 0.0
    try:
        if not outputs.wait_ready(5.0):
            raise RuntimeError("simulated I/O module not ready")
        base = time.monotonic() + 0.5
        jets.start(base)
        k = 0
        while k < ticks:
            lag = (time.monotonic() - base) * opts.fps - k
            if lag < 0:
                time.sleep(-lag / opts.fps)
            elif lag >= 1.0:
                skip = min(int(lag), ticks - 1 - k)
                res.skipped += skip
                k += skip
            t = k / opts.fps
            # The jet line first: what the air took this tick is gone from this frame on.
            edges = None
            while nxt_jet < len(by_jet) and by_jet[nxt_jet].mark_cm + opts.jet_cm <= travel_cm[k]:
                o = by_jet[nxt_jet]
                nxt_jet += 1
                o.jet_t = time_at(o.mark_cm + opts.jet_cm)
                if o.jet_t is None:
                    continue
                edges = device.sync() if edges is None else edges
                lanes = [lane for a, b, lane in spans if a <= o.across_cm < b]
                if any(air_on(lane, base + o.jet_t - valve_s, edges) for lane in lanes):
                    o.jetted = True
                    scene.jetted[o.id] = float(drawn_at[k])
            for cam in CAMERAS:
                moved = float(drawn_at[k] - drawn_at[k - 1]) if k else 0.0
                image, _ = renderers[cam].render(float(drawn_at[k]), 1.0, moved)
                for e in pipe.process(cam, Frame(k, t, image)).events:
                    if e["type"] == "reject":
                        d = res.decisions.get(e["track"])
                        res.fired[e["track"]] = d[1] if d is not None else None
            odo.append(pipe.belt.odometer(t))
            world.append(float(travel_cm[k]))
            res.odo_t.append(t)
            gate = pipe.jets.gate
            if gate.open != was_open:
                was_open = gate.open
                why = "opened" if gate.open else (gate.stale or "a bound fell")
                res.gate.append(GateEvent(t, gate.open, pipe.jets.stats.decided, gate.judged, why))
                if say is not None:
                    say(f"{_clock(t)}  trust gate {'OPEN' if gate.open else 'CLOSED'} after "
                        f"{pipe.jets.stats.decided} objects: {gate.bounds().describe()}")
            if gate.open and opened_for is None:
                opened_for = t
            if (later is not None and res.change_t is None and opened_for is not None
                    and t - opened_for >= opts.change_after_open_s):
                res.change_t, res.change_judged = t, gate.judged
                for o in objs:
                    if o.worker_px > drawn_at[k]:
                        scene.outcomes[o.id] = later[o.id]
                if say is not None:
                    say(f"{_clock(t)}  the worker is told to pick kind {opts.change_to} instead")
            if res.change_t is not None and not gate.open and close_seen_t is None:
                close_seen_t = t
            if say is not None and t - last_say >= say_every_s:
                last_say = t
                s = pipe.jets.stats
                say(f"{_clock(t)}  {pipe.track_counts['anterior']} objects, gate "
                    f"{'open' if gate.open else 'closed'}: {gate.bounds().describe()}; "
                    f"fired {s.fired}, worker picks {s.worker_picks}")
            k += 1
            if close_seen_t is not None and t - close_seen_t >= opts.end_after_s:
                break
        res.ticks = k
        res.seconds = k / opts.fps
        flushed = pipe.flush()
        for e in flushed.events:
            if e["type"] == "reject":
                d = res.decisions.get(e["track"])
                res.fired[e["track"]] = d[1] if d is not None else None
        outputs.wait_idle(2.0)
        all_edges = device.edges()
    finally:
        outputs.close()
    res.jet_stats = pipe.jets.stats
    sst = pipe.jets.schedule.stats
    res.late, res.blind, res.spared = sst.late, sst.blind, sst.spared
    res.summary = [f"jets          {pipe.jets.status()}"]
    if pipe.learning is not None:
        st = pipe.learning.learner.stats
        res.summary.append(f"learner       {st.done} steps, {st.exports} models, {st.skipped} "
                           f"steps skipped, {st.restarts} restarts")
    end = res.seconds
    for o in objs:
        outcome = scene.outcomes[o.id]
        res.targets[o.id] = outcome.target
        i = int(np.searchsorted(drawn_at, o.worker_px))
        if i < ticks and i / opts.fps <= end and not o.jetted:
            res.worker_removed[o.id] = outcome.removed
            res.worker_t[o.id] = i / opts.fps
    res.pulses = _attribute(objs, pulses_from_edges(all_edges, base, cfg.io.lanes), spans,
                            valve_s)
    return res


def _attribute(objs: list[LoopObject], pulses: list[tuple[int, float, float]],
               spans: list[tuple[float, float, int]], valve_s: float) -> list[PulseHit]:
    """Each pulse against the objects crossing the jet line while its air was on."""
    out = []
    for lane, on, off in pulses:
        hit = None
        for o in objs:
            if o.jet_t is None or not (on + valve_s <= o.jet_t <= off + valve_s):
                continue
            if any(a <= o.across_cm < b and ln == lane for a, b, ln in spans):
                hit = o
                break
        if hit is None or hit.jet_t is None:
            out.append(PulseHit(None, lane, on, None))
        else:
            ideal = hit.jet_t - valve_s - (off - on) / 2
            out.append(PulseHit(hit.id, lane, on, 1000 * (on - ideal)))
    return out


def _clock(t: float) -> str:
    return f"{int(t // 60)}:{int(t % 60):02d}"


def _pct(a: int, b: int) -> str:
    return f"{a} of {b} ({100 * a / b:.1f} %)" if b else f"{a} of 0"


def report(r: LoopResult) -> list[str]:
    """The numbers the story is told by (docs/jets.md, "The closed-loop twin")."""
    o = r.opts
    lines = [f"twin          {r.seconds:.0f} s of belt at {o.fps:g} fps, {o.width}x{o.height} at "
             f"{o.px_per_cm:g} px/cm; {r.skipped} of {r.ticks} ticks skipped (loop late)"]
    open_t = r.open_t
    if open_t is None:
        lines.append(f"gate          never opened ({len(r.decisions)} objects decided)")
    else:
        first = next(g for g in r.gate if g.opened)
        lines.append(f"gate          opened at {_clock(open_t)} after {first.decided} decided "
                     f"objects ({first.judged} judged)")
    closed = r.close_after_change
    if r.change_t is not None:
        lines.append(f"task change   at {_clock(r.change_t)}: " + (
            f"gate closed {closed.t - r.change_t:.1f} s later, {closed.judged - r.change_judged} "
            "judged objects after the change" if closed is not None else "gate did not close"))
    early = [g for g in r.gate if not g.opened and open_t is not None
             and (r.change_t is None or g.t < r.change_t)]
    if early:
        lines.append(f"              it also closed {len(early)} times before any change")
    # Objects the open gate decided on, before any change, judged by the task then in force.
    end = r.change_t if r.change_t is not None else r.seconds
    decided_open = {oid: d for d, oid in r.decisions.values() if oid is not None and d.gate_open}
    window = [ob for ob in r.objects if ob.id in decided_open and ob.jet_t is not None
              and ob.jet_t < end]
    audited = {ob.id for ob in window if decided_open[ob.id].audited}
    targets = [ob for ob in window if r.targets[ob.id] and ob.id not in audited]
    others = [ob for ob in window if not r.targets[ob.id]]
    fired_objs = [oid for oid in r.fired.values()]
    hit = sum(1 for oid in fired_objs if oid is not None and _obj(r, oid).jetted)
    lines.append(f"fired at      {_pct(hit, len(fired_objs))} hit (pulses whose object the "
                 "jets took)")
    if open_t is not None:
        lines.append(f"targets       removed by the jets while open: "
                     f"{_pct(sum(ob.jetted for ob in targets), len(targets))} of those not held "
                     f"back for audit ({len(audited)} audited)")
        # Told apart: air that spilled onto an object nobody aimed at (the jets' mechanics),
        # and a non-target the model itself decided to remove (the model's precision).
        aimed = {oid for oid in r.fired.values() if oid is not None}
        false = [ob for ob in others if ob.jetted]
        spilt = [ob for ob in false if ob.id not in aimed]
        lines.append(f"false fires   non-targets removed while open: "
                     f"{_pct(len(false), len(others))}")
        lines.append(f"  of which    hit by a pulse aimed at another object: "
                     f"{_pct(len(spilt), len(others))}; the model decided to remove them: "
                     f"{_pct(len(false) - len(spilt), len(others))}")
    missed = [ob for ob in targets if not ob.jetted]
    if missed:
        said = {oid: d for d, oid in r.decisions.values() if oid is not None}
        fired_at = {oid for oid in r.fired.values() if oid is not None}
        kept = sum(1 for ob in missed if ob.id in said and not said[ob.id].remove)
        air = sum(1 for ob in missed if ob.id in fired_at)
        none = sum(1 for ob in missed if ob.id not in said)
        lines.append(f"  not removed {len(missed)}: no decision {none}, the model kept {kept}, "
                     f"fired at but missed {air}, decided to fire but never fired "
                     f"{len(missed) - none - kept - air} (the schedule: {r.late} too late, "
                     f"{r.blind} withheld, {r.spared} spared for a kept neighbour)")
    errs = [p.error_ms for p in r.pulses if p.error_ms is not None]
    if errs:
        a = sorted(abs(e) for e in errs)
        lines.append(f"fire time     on-edge minus ideal: median {statistics.median(errs):+.2f} "
                     f"ms, |error| p50 {a[len(a) // 2]:.2f}, p99 "
                     f"{a[min(len(a) - 1, int(0.99 * len(a)))]:.2f}, max {a[-1]:.2f} ms "
                     f"({len(errs)} pulses on objects, "
                     f"{sum(p.object_id is None for p in r.pulses)} on nothing)")
    leads = list(r.commit_lead_ms.values())
    if leads:
        late = sum(1 for x in leads if x <= 0)
        lines.append(f"commits       {len(leads)} handed to the outputs, {late} after their "
                     "on-edge (the pipeline was late: the writer fires those late or skips them); "
                     f"least lead {min(leads):.0f} ms")
    slow = _slow_pulses(r)
    if slow:
        lines.append("  over 3 ms   " + ", ".join(slow))
    stray = [p for p in r.pulses if p.object_id is None]
    if stray:
        crossings = sorted(ob.jet_t for ob in r.objects if ob.jet_t is not None)
        off = []
        for p in stray:
            i = bisect.bisect_left(crossings, p.on_s)
            near = crossings[max(0, i - 1): i + 1]
            off.append(min((1000 * (c - p.on_s) for c in near), key=abs) if near else math.nan)
        lines.append("  on nothing: the nearest crossing was "
                     + ", ".join(f"{x:+.0f}" for x in off) + " ms from the on-edge")
    before, after = _picks(r, 10.0, open_t if open_t is not None else r.seconds), None
    if open_t is not None:
        after = _picks(r, open_t + 5.0, end)
    lines.append("worker picks  " + f"{before:.1f}/min while the gate was closed"
                 + (f", {after:.1f}/min while it was open" if after is not None else ""))
    return lines + [s for s in r.summary if s]


def _slow_pulses(r: LoopResult) -> list[str]:
    """Each pulse more than 3 ms off, with how early its commit reached the outputs: a commit
    that came later than the writer's lead says the pipeline was late, not the I/O."""
    out = []
    for p in r.pulses:
        if p.error_ms is None or abs(p.error_ms) <= 3.0:
            continue
        c = min((c for c in r.commits if p.lane in c.lanes), default=None,
                key=lambda c: abs(c.on_s - p.on_s))
        lead = r.commit_lead_ms.get(c.track) if c is not None and abs(c.on_s - p.on_s) < 0.1 \
            else None
        out.append(f"{p.error_ms:+.1f} ms" + (f" (committed {lead:.0f} ms ahead)"
                                              if lead is not None else ""))
    return out


def _obj(r: LoopResult, oid: int) -> LoopObject:
    return next(o for o in r.objects if o.id == oid)


def _picks(r: LoopResult, t0: float, t1: float) -> float:
    """The worker's picks per minute, between run times t0 and t1 (objects reaching them)."""
    if t1 - t0 < 10.0:
        return float("nan")
    n = sum(1 for oid, t in r.worker_t.items() if t0 <= t < t1 and r.worker_removed[oid])
    return 60.0 * n / (t1 - t0)
