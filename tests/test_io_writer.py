"""The writer thread's scheduling and safety rules, on the dry-run bus (no module, exact log).

The writer runs on a manual clock (tests/io_fixtures.py ManualClock) that moves in 1 ms steps,
waiting at each for the writer to write what is due: the times checked here are on that clock,
so they hold to the step on a loaded machine. Real latencies are measured in tools/bench_io.py."""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator
from typing import Any

import pytest

from firmware_io.config import parse_io_config
from firmware_io.dryrun import DryRunBus
from firmware_io.outputs import Outputs, ThreadOutputs, open_outputs
from tests.io_fixtures import ManualClock, pulses

STEP = 0.001  # the manual clock's step: an edge is written within one step of its time
TOL = STEP + 1e-6


def make(**io: Any) -> tuple[ThreadOutputs, DryRunBus, ManualClock]:
    clock = ManualClock()
    bus = DryRunBus(clock)
    out = ThreadOutputs(bus, parse_io_config({"backend": "dry-run", **io}), clock=clock)
    assert out.wait_ready(2)
    clock.attach(out.writer)
    return out, bus, clock


@pytest.fixture
def dry() -> Iterator[tuple[ThreadOutputs, DryRunBus, ManualClock]]:
    out, bus, clock = make()
    try:
        yield out, bus, clock
    finally:
        out.close()


Dry = tuple[ThreadOutputs, DryRunBus, ManualClock]


def after_start(bus: DryRunBus) -> list[tuple[float, int, bool]]:
    """The writes after the start-up all-off (which is one off per lane)."""
    w = bus.writes()
    assert [v for _, _, v in w[:4]] == [False] * 4
    return w[4:]


def test_start_writes_every_lane_off_first(dry: Dry) -> None:
    _, bus, _ = dry
    assert sorted(c for _, c, _ in bus.writes()[:4]) == [0, 1, 2, 3]


def test_pulse_on_and_off_at_their_times(dry: Dry) -> None:
    out, bus, clock = dry
    at = clock() + 0.05
    out.pulse(2, ms=40, at=at)
    clock.run(0.049)
    assert after_start(bus) == []  # not yet due
    clock.run(0.1)
    (t_on, t_off), = pulses(after_start(bus), 2)
    assert abs(t_on - at) < TOL
    assert abs((t_off - t_on) - 0.040) < TOL
    h = out.health()
    assert h["pulses"] == 1 and h["failed_writes"] == 0 and h["forced_off"] == 0


def test_default_width_is_pulse_ms() -> None:
    out, bus, clock = make(pulse_ms=60)
    try:
        out.pulse(0)
        clock.run(0.1)
        (t_on, t_off), = pulses(after_start(bus), 0)
        assert abs((t_off - t_on) - 0.060) < TOL
    finally:
        out.close()


def test_overlapping_pulses_on_one_lane_merge(dry: Dry) -> None:
    out, bus, clock = dry
    t = clock() + 0.03
    out.pulse(1, ms=60, at=t)
    out.pulse(1, ms=60, at=t + 0.03)  # starts while the first is on: extends it
    clock.run(0.2)
    spans = pulses(after_start(bus), 1)
    assert len(spans) == 1
    assert abs((spans[0][1] - spans[0][0]) - 0.090) < TOL


def test_off_write_fires_after_the_caller_died(
    dry: Dry, monkeypatch: pytest.MonkeyPatch
) -> None:
    out, bus, clock = dry
    crashes: list[type[BaseException]] = []
    monkeypatch.setattr(threading, "excepthook", lambda a: crashes.append(a.exc_type))

    def caller() -> None:
        out.pulse(3, ms=50)
        raise RuntimeError("caller crashed right after scheduling")

    th = threading.Thread(target=caller)
    th.start()
    th.join()
    assert crashes == [RuntimeError] and not th.is_alive()
    clock.settle()
    assert [v for _, c, v in after_start(bus) if c == 3] == [True]  # off not yet due
    clock.run(0.05)
    (t_on, t_off), = pulses(bus.writes(), 3)
    assert abs((t_off - t_on) - 0.050) < TOL


def test_long_pulse_forced_off_at_max_on(caplog: pytest.LogCaptureFixture) -> None:
    out, bus, clock = make(max_on_ms=50, pulse_ms=20)
    try:
        with caplog.at_level(logging.WARNING, logger="vegbot.io.safety"):
            out.pulse(0, ms=400)
            clock.run(0.049)
            assert pulses(bus.writes(), 0) == []
            clock.run(0.5)
        (t_on, t_off), = pulses(after_start(bus), 0)
        assert abs((t_off - t_on) - 0.050) < TOL
        assert out.health()["forced_off"] == 1
        msgs = [r.getMessage() for r in caplog.records if r.name == "vegbot.io.safety"]
        assert len(msgs) == 1 and "forced off" in msgs[0] and "max_on_ms 50" in msgs[0]
        assert caplog.records[0].__dict__["LANE"] == 0
    finally:
        out.close()


def test_set_on_is_capped_and_set_off_is_immediate() -> None:
    out, bus, clock = make(max_on_ms=80, pulse_ms=20)
    try:
        out.set(1, True)
        clock.run(0.1)
        assert len(pulses(bus.writes(), 1)) == 1  # the cap ended it
        out.set(2, True)
        clock.run(0.02)
        out.set(2, False)
        clock.settle()
        spans = dict((c, pulses(after_start(bus), c)) for c in (1, 2))
        assert abs((spans[1][0][1] - spans[1][0][0]) - 0.080) < TOL
        assert abs((spans[2][0][1] - spans[2][0][0]) - 0.020) < TOL
        assert out.health()["forced_off"] == 1
    finally:
        out.close()


def test_duty_cap_cuts_then_refuses(caplog: pytest.LogCaptureFixture) -> None:
    # Budget 0.25 s per 1 s window; 100 ms pulses every 150 ms: 100, 100, then 50 (cut),
    # then none (refused).
    out, bus, clock = make(max_duty=0.25, duty_window_s=1.0, max_on_ms=150, pulse_ms=100)
    try:
        t0 = clock() + 0.02
        with caplog.at_level(logging.WARNING, logger="vegbot.io.safety"):
            for i in range(4):
                out.pulse(0, at=t0 + 0.15 * i)
            clock.run(0.8)
        widths = [off - on for on, off in pulses(after_start(bus), 0)]
        assert len(widths) == 3
        assert abs(widths[0] - 0.1) < TOL and abs(widths[1] - 0.1) < TOL
        assert abs(widths[2] - 0.05) < 2 * TOL
        h = out.health()
        assert h["forced_off"] == 1 and h["duty_limited"] == 1
        text = " | ".join(r.getMessage() for r in caplog.records)
        assert "forced off" in text and "duty cap 25 %" in text and "refused" in text
    finally:
        out.close()


def test_all_off_cancels_what_is_queued(dry: Dry) -> None:
    out, bus, clock = dry
    out.set(0, True)
    out.pulse(1, ms=30, at=clock() + 0.15)
    clock.settle()
    assert any(c == 0 and v for _, c, v in bus.writes())
    out.all_off()
    clock.run(0.3)
    later = after_start(bus)
    assert not any(c == 1 and v for _, c, v in later), "the cancelled pulse still fired"
    assert [v for _, c, v in later if c == 0] == [True, False]
    assert all(not on for on in bus.read_coils(0, 4))


def test_late_pulse_is_skipped_not_fired(dry: Dry) -> None:
    out, bus, clock = dry
    out.pulse(0, ms=30, at=clock() - 1.0)
    clock.settle()
    assert after_start(bus) == []
    assert out.health()["late_skipped"] == 1


def test_bad_arguments_raise_in_the_caller(dry: Dry) -> None:
    out, _, _ = dry
    for bad in (4, -1, True, 1.0):
        with pytest.raises(ValueError, match="does not exist"):
            out.pulse(bad)  # type: ignore[arg-type]
    for ms in (0, -5, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="not a positive number"):
            out.pulse(0, ms=ms)
    with pytest.raises(ValueError, match="not a finite"):
        out.pulse(0, at=float("nan"))


def test_close_writes_all_off_and_ignores_later_calls(caplog: pytest.LogCaptureFixture) -> None:
    out, bus, clock = make(max_on_ms=5000, pulse_ms=20)
    out.set(0, True)
    out.set(3, True)
    clock.settle()
    assert bus.read_coils(0, 4) == [True, False, False, True]
    out.close()
    assert bus.read_coils(0, 4) == [False] * 4
    assert out.health()["stop_all_off_confirmed"] == 1
    assert not out.health()["writer_alive"]
    with caplog.at_level(logging.WARNING, logger="vegbot.io"):
        out.pulse(0)
        out.set(1, True)
    assert "pulse on lane 0 not delivered" in caplog.text
    out.close()  # twice is fine


def test_health_reports_the_agreed_keys() -> None:
    with open_outputs(parse_io_config({"backend": "dry-run"})) as out:
        assert isinstance(out, Outputs)
        assert out.wait_ready(2)
        out.pulse(0, ms=5)
        assert out.wait_idle(2)
        h = out.health()
    for key in ("connected", "failed_writes", "exception_replies", "outages", "last_error",
                "round_trip_ms", "writes", "forced_off", "lanes"):
        assert key in h
    assert h["connected"] is True and h["outages"] == 0 and h["writes"] >= 3
    assert h["round_trip_ms"] is not None and h["round_trip_ms"] < 5
