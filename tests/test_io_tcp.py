"""Outputs over Modbus TCP against the simulated module, judged by the module's own edge log."""

from __future__ import annotations

import logging
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import pytest

from firmware_io.config import IoConfig
from firmware_io.modbus_bus import ModbusTcpBus
from firmware_io.outputs import Outputs, open_outputs
from firmware_io.simdevice import SimIoDevice
from tests.io_fixtures import mbpoll_coils, pulses, sim, tcp_config, wait_for

__all__ = ["sim"]

FAST = {"reconnect_min_ms": 10, "reconnect_max_ms": 100, "timeout_ms": 50}


@pytest.fixture
def io(sim: SimIoDevice) -> Iterator[tuple[Outputs, SimIoDevice, IoConfig]]:
    cfg = tcp_config(sim, **FAST)
    out = open_outputs(cfg)
    try:
        assert out.wait_ready(2)
        yield out, sim, cfg
    finally:
        out.close()


def link_records(caplog: pytest.LogCaptureFixture, event: str) -> list[logging.LogRecord]:
    return [r for r in caplog.records if getattr(r, "IO_EVENT", None) == event]


def longest_span_ms(dev: SimIoDevice, coils: tuple[int, ...]) -> float:
    spans = [off - on for c in coils for on, off in pulses(dev.edges(), c)]
    return max(spans, default=0.0) * 1000


def test_all_coils_off_after_start_and_after_stop(sim: SimIoDevice) -> None:
    pre = ModbusTcpBus(*sim.tcp_address, 1, 0.5)  # a previous run left two jets on
    pre.connect()
    pre.write_coils(0, [True, False, True, True])
    pre.close()
    cfg = tcp_config(sim, **FAST, max_on_ms=5000)
    out = open_outputs(cfg)
    try:
        assert out.wait_ready(2)
        assert sim.coils(0, 4) == [False] * 4
        out.set(1, True)
        out.set(2, True)
        assert wait_for(lambda: sim.coils(0, 4) == [False, True, True, False], 2)
    finally:
        out.close()
    assert sim.coils(0, 4) == [False] * 4
    assert out.health()["stop_all_off_confirmed"] == 1


def cpu_burner(seconds: float) -> subprocess.Popen[bytes]:
    # A plain child process (multiprocessing's spawn would leave its resource tracker behind).
    code = f"import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end: pass"
    return subprocess.Popen([sys.executable, "-c", code])


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q / 100 * len(s)))]


def test_pulse_timing_under_cpu_load(sim: SimIoDevice) -> None:
    """On-edge error and width from the module's edge log while another process burns a CPU.
    The bounds are loose, functional ones (the module shares this noisy box here);
    tools/bench_io.py prints the real p50/p99."""
    with open_outputs(tcp_config(sim, timeout_ms=200)) as out:
        assert out.wait_ready(2)
        load = cpu_burner(3.0)
        try:
            time.sleep(0.2)
            t0 = time.monotonic() + 0.05
            asked = [(t0 + 0.025 * i, i % 4) for i in range(60)]
            for at, lane in asked:
                out.pulse(lane, ms=20, at=at)
            assert out.wait_idle(5)
            h = out.health()
        finally:
            load.wait(10)
    # At normal priority on a saturated machine a pulse may now and then be skipped as late
    # (that is what realtime_priority is for, docs/io.md); more than a few is a bug.
    assert h["failed_writes"] == 0 and h["late_skipped"] <= 3
    spans = {c: pulses(sim.edges(), c) for c in range(4)}
    on_err, width_err = [], []
    for at, lane in asked:
        match = next((sp for sp in spans[lane] if abs(sp[0] - at) < 0.05), None)
        if match is not None:
            spans[lane].remove(match)
            on_err.append(abs(match[0] - at) * 1000)
            width_err.append(abs((match[1] - match[0]) * 1000 - 20))
    assert len(on_err) >= len(asked) - 3 and not any(spans.values()), "stray or lost pulses"
    assert statistics.median(on_err) < 3 and pct(on_err, 90) < 10, sorted(on_err)
    assert statistics.median(width_err) < 3 and pct(width_err, 90) < 10, sorted(width_err)


def test_mbpoll_reads_back_what_vegbot_set(sim: SimIoDevice) -> None:
    cfg = tcp_config(sim, max_on_ms=20_000, pulse_ms=20)
    host, port = sim.tcp_address
    with open_outputs(cfg) as out:
        assert out.wait_ready(2)
        out.set(1, True)
        out.set(3, True)
        assert out.wait_idle(2)
        assert mbpoll_coils(["-m", "tcp", "-p", str(port), host], 4) == [0, 1, 0, 1]
    assert mbpoll_coils(["-m", "tcp", "-p", str(port), host], 4) == [0, 0, 0, 0]


def test_exception_reply_is_counted_as_such(io: tuple[Outputs, SimIoDevice, IoConfig],
                                            caplog: pytest.LogCaptureFixture) -> None:
    out, dev, _ = io
    caplog.set_level(logging.INFO, logger="vegbot.io")
    dev.answer_exceptions(4)
    out.pulse(0, ms=20)
    out.pulse(1, ms=20)
    assert wait_for(lambda: out.health()["exception_replies"] >= 2, 2)
    h = out.health()
    assert h["last_exception"]["code"] == 4
    assert "exception 4 (server device failure)" in h["last_error"]
    assert h["failed_writes"] >= 2 and h["outages"] == 0 and h["connected"]
    assert len(link_records(caplog, "refusal_start")) == 1
    dev.answer_exceptions(None)
    # The unconfirmed lanes are retried off, and pulses work again.
    assert wait_for(lambda: not out.health()["refusing"], 2)
    out.pulse(2, ms=20)
    assert out.wait_idle(2)
    assert len(link_records(caplog, "refusal_end")) == 1
    assert pulses(dev.edges(), 2) and not pulses(dev.edges(), 0)
    assert out.health()["outages"] == 0


def test_device_killed_mid_pulse_and_restarted(io: tuple[Outputs, SimIoDevice, IoConfig],
                                               caplog: pytest.LogCaptureFixture) -> None:
    out, dev, cfg = io
    caplog.set_level(logging.INFO, logger="vegbot.io")
    out.pulse(0, ms=80)
    assert wait_for(lambda: dev.coils(0, 1) == [True], 1)
    time.sleep(0.02)
    dev.stop()  # dies mid-pulse; its outputs drop with it
    for i in range(15):  # the belt keeps asking while the module is away
        out.pulse(i % 4, ms=20)
        time.sleep(0.02)
    assert out.health()["in_outage"] and out.health()["failed_writes"] > 0
    dev.restart()
    assert wait_for(lambda: out.health()["connected"], 2)
    out.pulse(1, ms=30)
    assert out.wait_idle(2)
    h = out.health()
    assert h["outages"] == 1 and h["writer_alive"]
    assert len(link_records(caplog, "outage_start")) == 1
    assert len(link_records(caplog, "outage_end")) == 1
    assert not [r for r in caplog.records if r.name.startswith("pymodbus")]
    (on, off), = pulses(dev.edges(), 1)
    assert abs((off - on) * 1000 - 30) < 10
    assert longest_span_ms(dev, cfg.lanes) <= 80 + cfg.timeout_ms


def test_dropped_connection_mid_pulse_still_ends_the_pulse_in_time(
    io: tuple[Outputs, SimIoDevice, IoConfig], caplog: pytest.LogCaptureFixture
) -> None:
    out, dev, cfg = io
    caplog.set_level(logging.INFO, logger="vegbot.io")
    out.pulse(2, ms=60)
    assert wait_for(lambda: dev.coils(2, 1) == [True], 1)
    dev.drop_connections()  # the module keeps its outputs: only vegbot can end this pulse
    assert wait_for(lambda: dev.coils(2, 1) == [False], 1)
    assert out.wait_idle(1)
    (on, off), = pulses(dev.edges(), 2)
    assert (off - on) * 1000 <= 60 + cfg.timeout_ms
    assert out.health()["outages"] == 1 and out.health()["connected"]
    assert len(link_records(caplog, "outage_start")) == 1


def test_restart_with_held_outputs_is_cleared_on_reconnect(
    io: tuple[Outputs, SimIoDevice, IoConfig]
) -> None:
    out, dev, cfg = io
    out.pulse(3, ms=50)
    assert wait_for(lambda: dev.coils(3, 1) == [True], 1)
    dev.stop(hold_outputs=True)  # a coupler that holds its outputs while it reboots
    time.sleep(0.2)
    dev.restart()
    t = time.monotonic()
    assert wait_for(lambda: dev.coils(3, 1) == [False], 2)
    # Back within one backoff step and one write: this case is what the module's own
    # watchdog is for (docs/io.md); vegbot's part is to clear it at once on reconnect.
    assert time.monotonic() - t < (cfg.reconnect_max_ms + cfg.timeout_ms) / 1000 + 0.1


def test_silent_module_never_stalls_the_caller(io: tuple[Outputs, SimIoDevice, IoConfig],
                                               caplog: pytest.LogCaptureFixture) -> None:
    out, dev, cfg = io
    caplog.set_level(logging.INFO, logger="vegbot.io")
    dev.go_silent()
    worst = 0.0
    for i in range(40):
        t = time.perf_counter()
        out.pulse(i % 4, ms=10)  # while the writer sits in 50 ms timeouts
        worst = max(worst, time.perf_counter() - t)
        time.sleep(0.01)
    h: dict[str, Any] = out.health()
    assert worst < 0.02, f"a call blocked {worst * 1000:.1f} ms"
    assert h["in_outage"] and "no reply" in h["last_error"] and h["failed_writes"] > 1
    dev.go_silent(False)
    assert wait_for(lambda: out.health()["connected"], 2)
    assert len(link_records(caplog, "outage_start")) == 1
    assert len(link_records(caplog, "outage_end")) == 1
    assert dev.coils(0, 4) == [False] * 4
    out.pulse(0, ms=20)
    assert out.wait_idle(2) and pulses(dev.edges(), 0)[-1]


def test_unreachable_at_start_is_an_outage_not_an_error(sim: SimIoDevice) -> None:
    cfg = tcp_config(sim, **FAST)
    sim.stop()
    out = open_outputs(cfg)
    try:
        assert out.wait_ready(1) is False
        h = out.health()
        assert h["outages"] == 1 and not h["connected"] and "Connection refused" in h["last_error"]
        out.pulse(0)  # no exception
        sim.restart()
        assert wait_for(lambda: out.health()["connected"], 2)
    finally:
        out.close()


def test_keepalive_feeds_an_idle_module_and_finds_a_dead_one(sim: SimIoDevice) -> None:
    with open_outputs(tcp_config(sim, **FAST, keepalive_ms=50)) as out:
        assert out.wait_ready(2)
        before = sim.requests
        time.sleep(0.4)
        assert sim.requests - before >= 4  # a module watchdog of >= 100 ms stays fed
        assert sim.edges() == []  # by reads: no coil was touched
        sim.stop()
        assert wait_for(lambda: out.health()["in_outage"], 2)  # found without any pulse
        assert out.health()["failed_writes"] == 0
        sim.restart()
        assert wait_for(lambda: out.health()["connected"], 2)
