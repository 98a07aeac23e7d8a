"""The jets: schedule under speed changes and stops, one pulse per object (on a real Modbus
server), the trust gate and its staleness, the audit fraction, jet misses, honest labels."""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np
import pytest

from daemon.config import JetLane, JetsConfig, parse_config
from daemon.jets.decide import Decider, audit_draw
from daemon.jets.gate import TrustGate, wilson
from daemon.jets.geometry import lanes_for, pulse_ms
from daemon.jets.schedule import Commit, Schedule
from daemon.jets.stage import JetStage
from daemon.observe import Label
from daemon.runtime.pipeline import Pipeline
from daemon.timebase import Clocks
from daemon.vision.belt import BeltMotion
from daemon.vision.track import TrackSummary

FPS = 30.0
SCENE: dict[str, Any] = {
    "belt": {"speed_cm_s": 50.0},
    "cameras": {"fps": FPS, "distance_cm": 90.0, "px_per_cm": 12.0,
                "anterior": {"source": "a.mp4"}, "posterior": {"source": "p.mp4"}},
}


def _cfg(**jets: Any) -> Any:
    return parse_config({**SCENE, "jets": {"mode": "assist", "distance_cm": 40.0, **jets}})


class Belt:
    """A belt driven tick by tick at a chosen speed, measured every tick."""

    def __init__(self, speed: float) -> None:
        self.motion = BeltMotion(speed)
        self.t = 0.0
        self.motion.advance(0.0, [speed])

    def run(self, seconds: float, speed: float, each: Any = None) -> None:
        for _ in range(round(seconds * FPS)):
            self.t += 1 / FPS
            self.motion.advance(self.t, [speed] * 3)
            if each is not None:
                each(self.t)


def _schedule(belt: Belt, cfg: JetsConfig | None = None) -> tuple[Schedule, list[Commit]]:
    fired: list[Commit] = []
    cfg = cfg or JetsConfig(mode="assist", distance_cm=40.0)
    return Schedule(cfg, Clocks(FPS, belt.motion), valve_s=0.010, fire=fired.append), fired


def _true_crossing(belt: BeltMotion, target_cm: float, t_max: float) -> float:
    """When the odometer really reached target_cm (fine search over the recorded ticks)."""
    ts = np.arange(0.0, t_max, 1e-4)
    odo = np.array([belt.odometer(t) for t in ts])
    return float(ts[np.searchsorted(odo, target_cm)])


def test_pulse_follows_a_speed_change_before_the_jet() -> None:
    belt = Belt(50.0)
    sched, fired = _schedule(belt)
    sched.add(1, mark_cm=0.0, across_cm=0.0, radius_cm=3.0)
    belt.run(0.3, 50.0, sched.tick)
    belt.run(2.0, 25.0, sched.tick)  # halves the speed on the way
    assert len(fired) == 1
    c = fired[0]
    width = pulse_ms(sched.cfg, 3.0, 25.0)
    assert c.ms == pytest.approx(width)
    ideal = _true_crossing(belt.motion, 40.0, belt.t) - 0.010 - width / 2000
    assert abs(c.on_s - ideal) < 0.002, (c.on_s, ideal)
    at_50 = 40.0 / 50.0 - 0.010 - width / 2000
    assert c.on_s > at_50 + 0.3  # a schedule frozen at the first speed would be far too early


def test_no_pulse_while_the_belt_stands_then_on_time_after_it_restarts() -> None:
    belt = Belt(50.0)
    sched, fired = _schedule(belt)
    sched.add(1, mark_cm=0.0, across_cm=0.0, radius_cm=3.0)
    belt.run(0.5, 50.0, sched.tick)  # 25 cm: still 15 cm before the jet
    belt.run(3.0, 0.0, sched.tick)
    assert fired == []
    belt.run(1.0, 50.0, sched.tick)
    assert len(fired) == 1
    ideal = _true_crossing(belt.motion, 40.0, belt.t) - 0.010 - fired[0].ms / 2000
    assert abs(fired[0].on_s - ideal) < 0.003


def test_pulse_on_a_decelerating_belt_is_on_time() -> None:
    # The belt slows from 50 cm/s at 100 cm/s^2 as the object nears the jet: a plan at the
    # speed measured when committing (0.1 s ahead) would fire ~5 ms early.
    belt = Belt(50.0)
    sched, fired = _schedule(belt)
    sched.add(1, mark_cm=0.0, across_cm=0.0, radius_cm=3.0)
    belt.run(0.5, 50.0, sched.tick)
    v = 50.0
    for _ in range(round(0.4 * FPS)):
        v -= 100.0 / FPS
        belt.t += 1 / FPS
        belt.motion.advance(belt.t, [v + 50.0 / FPS] * 3)  # the frame's mean speed
        sched.tick(belt.t)
    belt.run(0.5, v, sched.tick)
    assert len(fired) == 1
    ideal = _true_crossing(belt.motion, 40.0, belt.t) - 0.010 - fired[0].ms / 2000
    assert abs(fired[0].on_s - ideal) < 0.001, (fired[0].on_s, ideal)


def test_a_belt_stopping_short_of_the_jet_is_not_fired_at() -> None:
    # It stops 1 cm before the object's centre reaches the jet line: the arrival is unknown.
    belt = Belt(50.0)
    sched, fired = _schedule(belt)
    stop_cm = 40.0 - 1.0
    decel = 50.0 ** 2 / 2 / 14.0  # from 50 cm/s to 0 over the last 14 cm
    sched.add(1, mark_cm=0.0, across_cm=0.0, radius_cm=3.0)
    belt.run((stop_cm - 14.0) / 50.0, 50.0, sched.tick)
    v = 50.0
    while v > 0:
        nv = max(v - decel / FPS, 0.0)
        belt.t += 1 / FPS
        belt.motion.advance(belt.t, [(v + nv) / 2] * 3)
        sched.tick(belt.t)
        v = nv
    belt.run(2.0, 0.0, sched.tick)
    assert fired == []


def test_unmeasured_belt_is_not_fired_blind() -> None:
    belt = Belt(10.0)
    sched, fired = _schedule(belt)
    sched.add(1, mark_cm=0.0, across_cm=0.0, radius_cm=3.0)  # due in 4 s at 10 cm/s
    belt.run(0.3, 10.0, sched.tick)
    # nothing measures the belt any more (an empty view): a stop would go unseen
    for _ in range(round(6.0 * FPS)):
        belt.t += 1 / FPS
        belt.motion.advance(belt.t, [])
        sched.tick(belt.t)
    assert fired == [] and sched.stats.blind == 1


def test_one_pulse_per_object_on_a_real_modbus_server() -> None:
    from firmware_io.config import parse_io_config
    from firmware_io.outputs import open_outputs

    out = open_outputs(parse_io_config({"backend": "sim", "writer": "thread"}))
    try:
        assert out.wait_ready(5.0)
        assert out.device is not None
        belt = Belt(50.0)
        base = time.monotonic() + 0.2
        clocks = Clocks(FPS, belt.motion, io_base=base)

        def fire(c: Commit) -> None:
            for lane in c.lanes:
                out.pulse(lane, c.ms, at=clocks.io_s(c.on_s))

        sched = Schedule(JetsConfig(mode="assist", distance_cm=20.0), clocks, 0.0, fire)
        for _ in range(3):  # the same object decided three times
            sched.add(7, mark_cm=0.0, across_cm=0.0, radius_cm=3.0)
        sched.add(8, mark_cm=-10.0, across_cm=0.0, radius_cm=3.0)

        def tick(t: float) -> None:
            while time.monotonic() < base + t:  # run the belt in real time
                time.sleep(0.001)
            sched.tick(t)

        belt.run(1.0, 50.0, tick)
        assert out.wait_idle(2.0)
        ons = [(t, c) for t, c, v in out.device.edges() if v and c == 0]
        assert len(ons) == 2, out.device.edges()
        assert sched.stats.committed == 2
    finally:
        out.close()


def test_lanes_and_pulse_width() -> None:
    lanes = (JetLane(-10, 0, 0), JetLane(0, 10, 1))
    assert lanes_for(-5.0, 2.0, lanes) == [0]
    assert lanes_for(0.3, 2.0, lanes) == [0, 1]  # its core straddles the border: both
    assert lanes_for(1.5, 2.0, lanes) == [1]  # only its rim crosses: the nearer one
    assert lanes_for(30.0, 2.0, lanes) == []
    cfg = JetsConfig()
    assert pulse_ms(cfg, 3.0, 50.0) == pytest.approx(60.0)  # 3 cm of object at 50 cm/s
    assert pulse_ms(cfg, 0.5, 50.0) == cfg.pulse_min_ms
    assert pulse_ms(cfg, 3.0, 5.0) == cfg.pulse_max_ms


def _open_gate(gate: TrustGate, rng: np.random.Generator, n: int = 600) -> None:
    for i in range(n):
        remove = rng.random() < 1 / 7
        gate.decided(remove)
        gate.judge(remove, remove)
        gate.update(float(i), None)


def test_gate_opens_on_a_good_model_and_never_on_a_coin() -> None:
    rng = np.random.default_rng(0)
    good = TrustGate(JetsConfig())
    _open_gate(good, rng)
    assert good.open
    bad = TrustGate(JetsConfig())
    for i in range(3000):
        remove = rng.random() < 1 / 7
        worker = rng.random() < 1 / 7
        bad.decided(remove)
        bad.judge(remove, worker)
        bad.update(float(i), None)
    assert not bad.open and bad.opened == 0


def test_gate_closes_soon_after_a_task_change() -> None:
    """The worker switches to another kind: the targets the model keeps and the worker now
    takes close the gate through the change detector, long before the 200-object window
    forgets the old task; the same model before the change is left alone."""
    closes = []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        gate = TrustGate(JetsConfig())
        _open_gate(gate, rng)
        assert gate.open
        for i in range(600):  # a good model, a worker erring 1 %: the gate stays open
            remove = rng.random() < 1 / 7
            gate.decided(remove)
            if not remove:  # while open, would-remove objects are jetted
                gate.judge(remove, rng.random() < 0.005)
            gate.update(600.0 + i, None)
        assert gate.open and gate.closed == 0, seed
        judged = 0
        while gate.open:
            remove = rng.random() < 1 / 7  # the old kind, now a non-target: jetted
            gate.decided(remove)
            if not remove:
                judged += 1
                gate.judge(False, rng.random() < (1 / 7) / (6 / 7))  # the new kind, picked
            gate.update(2000.0 + judged, None)
            assert judged < 200, seed
        assert gate.why == "recent recall below the bar"
        closes.append(judged)
        for i in range(100):  # closed, every object is judged: the new kind keeps it closed
            remove = rng.random() < 1 / 7
            gate.decided(remove)
            gate.judge(remove, (not remove) and rng.random() < (1 / 7) / (6 / 7))
            gate.update(3000.0 + i, None)
            assert not gate.open, (seed, i)
    assert sorted(closes)[8] <= 50, closes  # the 90th percentile of 10


def test_stale_model_closes_the_gate(caplog: pytest.LogCaptureFixture) -> None:
    cfg = _cfg(stale_model_s=60.0)
    stage = JetStage(cfg, Clocks(FPS, BeltMotion(50.0)))
    rng = np.random.default_rng(1)
    stage.step([{"type": "prediction", "track": 1, "p_remove": 0.1, "model": 3}], 0, 0.0, True)
    _open_gate(stage.gate, rng)
    stage.step([], 0, 10.0, True)
    assert stage.gate.open
    with caplog.at_level(logging.WARNING, logger="vegbot.jets"):
        stage.step([], 0, 61.0, True)
    assert not stage.gate.open
    assert any("trust gate CLOSED" in r.message and "no new model" in r.message
               for r in caplog.records)
    # a new model opens it again; a dead learner closes it
    stage.step([{"type": "prediction", "track": 2, "p_remove": 0.1, "model": 4}], 0, 62.0, True)
    assert stage.gate.open
    stage.step([], 0, 63.0, False)
    assert not stage.gate.open and stage.gate.stale == "learner process not running"


def test_audit_fraction_is_honoured() -> None:
    n = 20000
    draws = [audit_draw(t, 0) for t in range(1, n + 1)]
    for frac in (0.1, 0.25):
        got = sum(d < frac for d in draws) / n
        assert abs(got - frac) < 4 * math.sqrt(frac * (1 - frac) / n), (frac, got)
    gate = TrustGate(JetsConfig())
    gate.open = True
    dec = Decider(JetsConfig(mode="assist", distance_cm=40.0), 0.5, gate)
    ds = [dec.decide(t, 0.9, 1) for t in range(1, n + 1)]
    audited = sum(d.audited for d in ds)
    assert abs(audited / n - 0.1) < 4 * math.sqrt(0.09 / n)
    assert all(d.fire != d.audited for d in ds)
    # deterministic: the same track is always drawn the same way
    assert [dec.decide(t, 0.9, 1).audited for t in range(1, 50)] == [d.audited for d in ds[:49]]


def test_wilson_matches_the_textbook_value() -> None:
    lo, hi = wilson(95, 100)
    assert lo == pytest.approx(0.8882, abs=1e-4) and hi == pytest.approx(0.9785, abs=1e-4)


def _summary(track: int) -> TrackSummary:
    return TrackSummary(track, "anterior", 0, 10, 0.0, 0.3, mark_cm=0.0, across_cm=0.0,
                        radius_cm=3.0, colour=(0.0, 0.0, 0.0), hits=10, crops=())


def _fired_stage(physical: bool) -> tuple[JetStage, Belt]:
    belt = Belt(50.0)
    stage = JetStage(_cfg(mode="active"), Clocks(FPS, belt.motion), physical=physical)
    stage.on_track(_summary(5))
    stage.step([{"type": "prediction", "track": 5, "p_remove": 0.97, "model": 2}], 0, belt.t,
               True)
    rejects: list[dict[str, Any]] = []
    belt.run(1.5, 50.0, lambda t: rejects.extend(stage.step([], 0, t, True)))
    assert [r["track"] for r in rejects] == [5] and rejects[0]["lane"] == 0
    return stage, belt


def test_jet_miss_is_counted_and_its_label_trains(caplog: pytest.LogCaptureFixture) -> None:
    stage, belt = _fired_stage(physical=True)
    with caplog.at_level(logging.WARNING, logger="vegbot.jets"):
        assert stage.on_label(5, removed=False, t=belt.t) is True
    assert stage.stats.jet_misses == 1
    assert stage.outcomes[5].jet_miss and stage.outcomes[5].fired
    assert any("jet miss" in r.message for r in caplog.records)
    assert stage.gate.judged == 0  # a miss is no random sample of would-fire objects


def test_a_jetted_object_never_becomes_a_training_label() -> None:
    stage, belt = _fired_stage(physical=True)

    class Learning:
        def __init__(self) -> None:
            self.labels: list[tuple[int, bool]] = []
            self.learner = type("L", (), {"alive": True})()

        def on_label(self, tr: TrackSummary, removed: bool) -> None:
            self.labels.append((tr.id, removed))

        def events(self) -> list[dict[str, Any]]:
            return []

    pipe = Pipeline(stage.cfg)
    pipe.jets = stage
    learning = Learning()
    pipe.learning = learning  # type: ignore[assignment]
    labels = [Label(_summary(n), removed, 0, belt.t, None, False)
              for n, removed in ((5, True), (6, True), (7, False))]
    out = pipe._labelled(labels)
    assert learning.labels == [(6, True), (7, False)]  # 5 was fired at and is gone
    assert [e["track"] for e in out.events] == [5, 6, 7]  # every label is still reported
    assert stage.stats.jetted == 1 and stage.stats.worker_picks == 1


def test_replay_rejects_are_decisions_only() -> None:
    stage, belt = _fired_stage(physical=False)
    assert stage.on_label(5, removed=True, t=belt.t) is True  # the worker's label stands
    assert stage.stats.jet_misses == 0 and stage.stats.jetted == 0
    assert stage.gate.judged == 1


def test_observe_never_fires() -> None:
    belt = Belt(50.0)
    stage = JetStage(_cfg(mode="observe"), Clocks(FPS, belt.motion))
    stage.gate.open = True
    stage.on_track(_summary(5))
    stage.step([{"type": "prediction", "track": 5, "p_remove": 0.99, "model": 2}], 0, 0.0, True)
    out: list[dict[str, Any]] = []
    belt.run(1.5, 50.0, lambda t: out.extend(stage.step([], 0, t, True)))
    assert out == [] and stage.stats.fired == 0


TWO_LANES = (JetLane(-10.0, 0.0, 0), JetLane(0.0, 10.0, 1))


def _air(c: Commit, valve_s: float = 0.010) -> tuple[float, float]:
    """When the valve's air is on at the jet line: the coil delayed by the valve response."""
    return c.on_s + valve_s, c.on_s + valve_s + c.ms / 1000


def test_second_lane_is_not_fired_onto_a_kept_neighbour() -> None:
    # The target straddles the lane border (its centre in lane 0); beside it, in lane 1 and at
    # the same point along the belt, an object the model keeps.
    belt = Belt(50.0)
    sched, fired = _schedule(belt, JetsConfig(mode="assist", distance_cm=40.0, lanes=TWO_LANES))
    sched.keep(2, mark_cm=0.5, across_cm=5.0, radius_cm=3.0)
    assert sched.add(1, mark_cm=0.0, across_cm=-0.5, radius_cm=3.0)
    belt.run(1.5, 50.0, sched.tick)
    assert len(fired) == 1 and fired[0].lanes == [0]
    assert fired[0].ms == pytest.approx(60.0)  # its own lane's air is untouched
    assert sched.stats.lanes_dropped == 1
    # With nobody beside it, both lanes fire (docs/jets.md, "Two lanes").
    belt2 = Belt(50.0)
    sched2, fired2 = _schedule(belt2, JetsConfig(mode="assist", distance_cm=40.0,
                                                 lanes=TWO_LANES))
    sched2.keep(2, mark_cm=12.0, across_cm=5.0, radius_cm=3.0)  # well behind it
    sched2.add(1, mark_cm=0.0, across_cm=-0.5, radius_cm=3.0)
    belt2.run(1.5, 50.0, sched2.tick)
    assert [c.lanes for c in fired2] == [[0, 1]]


@pytest.mark.parametrize("behind", [True, False])
def test_air_is_trimmed_to_the_gap_before_a_kept_neighbour(behind: bool) -> None:
    # 60 ms at 50 cm/s sweeps 1.5 cm either side of the target's centre; the kept neighbour's
    # core (radius 4: its middle 4 cm) begins 1 cm from that centre, in the same lane.
    belt = Belt(50.0)
    sched, fired = _schedule(belt)
    sign = 1.0 if behind else -1.0
    sched.keep(2, mark_cm=sign * 3.0, across_cm=0.0, radius_cm=4.0)
    sched.add(1, mark_cm=0.0, across_cm=0.0, radius_cm=3.0)
    belt.run(1.5, 50.0, sched.tick)
    assert len(fired) == 1 and sched.stats.trimmed == 1
    c = fired[0]
    assert c.ms == pytest.approx(50.0)  # 2.5 cm of belt at 50 cm/s
    on, off = _air(c)
    centre = _true_crossing(belt.motion, 40.0, belt.t)
    core_edge = _true_crossing(belt.motion, 40.0 + sign * 1.0, belt.t)
    assert on < centre < off  # the target is still struck
    if behind:
        assert off <= core_edge + 1e-3 and on == pytest.approx(centre - 0.030, abs=1e-3)
    else:
        assert on >= core_edge - 1e-3 and off == pytest.approx(centre + 0.030, abs=1e-3)


def test_a_target_under_a_kept_neighbours_core_is_spared() -> None:
    belt = Belt(50.0)
    sched, fired = _schedule(belt)
    sched.keep(2, mark_cm=0.5, across_cm=1.0, radius_cm=3.0)  # its core holds the target's centre
    sched.add(1, mark_cm=0.0, across_cm=0.0, radius_cm=3.0)
    belt.run(1.5, 50.0, sched.tick)
    assert fired == [] and sched.stats.spared == 1
    assert sched.kept == {}  # forgotten once past the jet: memory stays bounded


def test_the_stage_keeps_the_air_off_what_the_model_kept() -> None:
    # Two objects side by side: the model removes the one straddling the border and keeps its
    # neighbour in lane 1; the stage must tell the schedule about the kept one.
    belt = Belt(50.0)
    cfg = parse_config({**SCENE, "jets": {
        "mode": "active", "distance_cm": 40.0,
        "lanes": [{"from_cm": -10.0, "to_cm": 0.0, "io_lane": 0},
                  {"from_cm": 0.0, "to_cm": 10.0, "io_lane": 1}]}})
    stage = JetStage(cfg, Clocks(FPS, belt.motion))
    for track, across in ((5, -0.5), (6, 5.0)):
        stage.on_track(TrackSummary(track, "anterior", 0, 10, 0.0, 0.3, mark_cm=0.0,
                                    across_cm=across, radius_cm=3.0, colour=(0.0, 0.0, 0.0),
                                    hits=10, crops=()))
    stage.step([{"type": "prediction", "track": 6, "p_remove": 0.02, "model": 2},
                {"type": "prediction", "track": 5, "p_remove": 0.97, "model": 2}], 0, belt.t,
               True)
    rejects: list[dict[str, Any]] = []
    belt.run(1.5, 50.0, lambda t: rejects.extend(stage.step([], 0, t, True)))
    assert [(r["track"], r["lanes"]) for r in rejects] == [(5, [0])]


def lagging_schedule(lag_s: float, fire: Any) -> tuple[Belt, JetsConfig, Schedule]:
    """A live schedule whose frames are each processed lag_s after their stamp."""
    base = 1000.0
    belt = Belt(50.0)
    cfg = JetsConfig(mode="assist", distance_cm=40.0)
    clocks = Clocks(FPS, belt.motion, io_base=base, wall=lambda: base + belt.t + lag_s)
    return belt, cfg, Schedule(cfg, clocks, valve_s=0.010, fire=fire)


def test_live_commits_are_due_by_the_real_clock_not_the_frames_stamp() -> None:
    # Each frame is processed 60 ms after its stamp (camera latency plus the pipeline's work).
    # Judged by the stamp, a pulse would reach the writer only 7-40 ms before its on-edge; by
    # the real clock it still gets its commit_s, less at most one frame interval.
    lag_s = 0.060
    leads: list[float] = []
    belt, cfg, sched = lagging_schedule(
        lag_s, lambda c: leads.append(c.on_s - (belt.t + lag_s)))
    for i in range(12):  # marks spread over a frame interval and more: every phase
        sched.add(i, mark_cm=i * 0.37, across_cm=0.0, radius_cm=3.0)
    belt.run(2.0, 50.0, sched.tick)
    assert len(leads) == 12
    assert min(leads) > cfg.commit_s - 1 / FPS - 1e-6, leads
    assert max(leads) <= cfg.commit_s + 1e-6


def test_live_a_pulse_whose_on_edge_has_passed_by_the_real_clock_is_late_not_fired() -> None:
    # The pipeline stalled: frames are processed 0.5 s after their stamps. A plan whose on-edge
    # lies between the frame's stamp and the real time has passed; committed, the writer would
    # fire a stub of it after the object had gone by.
    fired: list[Any] = []
    belt, _, sched = lagging_schedule(0.5, fired.append)
    belt.run(0.5, 50.0, sched.tick)
    # Decided at stamp 0.5 s (real time 1.0 s): its centre meets the jet at 0.8 s, so by the
    # stamp the on-edge is still ahead, by the real clock it has passed.
    sched.add(1, mark_cm=0.0, across_cm=0.0, radius_cm=3.0)
    belt.run(1.5, 50.0, sched.tick)
    assert fired == []
    assert sched.stats.late == 1 and sched.stats.committed == 0


def _held_run_pulse_error(anchored: bool) -> float:
    """On-edge error (s) of the one pulse at an object marked inside a held run (below)."""
    motion = BeltMotion(50.0)
    fired: list[Commit] = []
    sched = Schedule(JetsConfig(mode="assist", distance_cm=30.0), Clocks(FPS, motion),
                     valve_s=0.010, fire=fired.append)
    pair = {60: [40.0, 40.0], 61: [40.0, 40.0]}
    mark_k = 64
    for k in range(150):
        t = k / FPS
        motion.advance(t, pair.get(k, [65.0] * 3 if k < 60 else [65.0]))
        if k == mark_k + 2:  # its track ends, the model decides: the mark read as it stood
            sched.add(1, motion.odometer(mark_k / FPS), 0.0, 3.0,
                      mark_t=mark_k / FPS if anchored else None)
        sched.tick(t)
    assert len(fired) == 1
    crossing = mark_k / FPS + 30.0 / 65.0  # the belt really ran at 65 throughout
    return fired[0].on_s - (crossing - 0.010 - fired[0].ms / 2000)


def test_a_target_follows_the_odometer_when_it_integrates_a_held_run_again() -> None:
    # As in tests/test_belt.py: 65 cm/s seen by three objects, then a touching pair's two slow
    # ticks taken for a slowdown, then a lone object at 65 held against the falling prediction
    # until confirmed, when the odometer integrates the held ticks again at their samples. An
    # object marked inside the held run was marked on the old readings; planned on them, its
    # pulse went out by the travel the held run had lost (34 ms early); following the
    # correction at its mark's time, what is left is the commit made while the run was still
    # held (5 ms).
    standing, anchored = _held_run_pulse_error(False), _held_run_pulse_error(True)
    assert standing < -0.025
    assert abs(anchored) < 0.008 and abs(anchored) < 0.3 * abs(standing), (standing, anchored)
