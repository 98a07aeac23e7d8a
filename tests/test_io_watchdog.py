"""The module's own watchdog: armed at connect, kept fed on an idle link, and what turns a coil
off when the I/O process is SIGKILLed mid-pulse — against the simulated module, whose WAGO-style
watchdog really drops its outputs."""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
import time

import pytest

from firmware_io import watchdog
from firmware_io.bus import DeviceException
from firmware_io.config import IoConfigError, parse_io_config
from firmware_io.modbus_bus import open_bus
from firmware_io.outputs import open_outputs
from firmware_io.simdevice import SimIoDevice
from tests.io_fixtures import pulses, sim, tcp_config, wait_for

__all__ = ["sim"]

ARMED = {"watchdog": "wago", "watchdog_ms": 200, "keepalive_ms": 50}


def test_sim_watchdog_drops_outputs_unfed_and_refuses_until_restarted(sim: SimIoDevice) -> None:
    cfg = tcp_config(sim, **ARMED)
    bus = open_bus(cfg)
    bus.connect()
    try:
        assert watchdog.arm(bus, cfg) == "200 ms, status running"
        assert sim.watchdog() == {"time_ms": 200, "mask": watchdog.WAGO_FEEDERS,
                                  "status": watchdog.RUNNING, "expiries": 0}
        bus.write_coil(1, True)
        on = time.monotonic()
        assert wait_for(lambda: sim.coils(1, 1) == [False], 2)
        (t_on, t_off), = pulses(sim.edges(), 1)
        # The timer runs from the feed, stamped when the request arrives, a few microseconds
        # before the coil's edge is stamped by the write it carries: the pulse may be short of
        # 200 ms by that much (199.98 ms in one CI run), never by a millisecond.
        assert 0.199 <= t_off - t_on < 0.25 and t_on >= on - 0.05
        assert sim.watchdog()["status"] == watchdog.EXPIRED
        with pytest.raises(DeviceException) as exc:
            bus.write_coil(1, True)
        assert exc.value.code == 4
        watchdog.arm(bus, cfg)  # restarts it
        bus.write_coil(1, False)
        assert sim.watchdog()["status"] == watchdog.RUNNING
    finally:
        bus.close()


def test_keepalive_keeps_an_armed_watchdog_fed_on_an_idle_link(sim: SimIoDevice) -> None:
    # 1 s, so that this process's own load (the module runs in it too) cannot starve it.
    cfg = tcp_config(sim, writer="thread", watchdog="wago", watchdog_ms=1000, keepalive_ms=100,
                     max_on_ms=2000)
    with open_outputs(cfg) as out:
        assert out.wait_ready(3)
        assert out.health()["module_watchdog"] == "1000 ms, status running"
        time.sleep(2.5)  # idle: only keepalive reads feed it
        assert sim.watchdog()["expiries"] == 0
        out.pulse(0, ms=30)
        assert out.wait_idle(2)
    assert len(pulses(sim.edges(), 0)) == 1


def test_a_watchdog_that_cannot_be_armed_is_an_error_then_armed_on_recovery(
    sim: SimIoDevice, caplog: pytest.LogCaptureFixture
) -> None:
    sim.answer_exceptions(1)  # like a module without these registers
    with caplog.at_level(logging.ERROR, logger="vegbot.io"), \
            open_outputs(tcp_config(sim, writer="thread", **ARMED)) as out:
        assert wait_for(lambda: str(out.health()["module_watchdog"]).startswith("failed"), 3)
        assert "module watchdog not armed" in caplog.text
        sim.answer_exceptions(None)
        assert wait_for(lambda: out.health()["module_watchdog"] == "200 ms, status running", 5)
    assert sim.watchdog()["time_ms"] == 200


def test_watchdog_config_is_checked_against_the_pulse_and_the_keepalive() -> None:
    base = {"backend": "tcp", "host": "127.0.0.1", "lanes": [0]}
    with pytest.raises(IoConfigError, match="keepalive_ms: 500 must be 1..100"):
        parse_io_config({**base, "watchdog": "wago", "watchdog_ms": 200})
    with pytest.raises(IoConfigError, match="more than max_on_ms 250"):
        parse_io_config({**base, **ARMED, "watchdog_ms": 300, "keepalive_ms": 100})
    with pytest.raises(IoConfigError, match="multiple of 100"):
        parse_io_config({**base, **ARMED, "watchdog_ms": 150})
    with pytest.raises(IoConfigError, match="dry-run"):
        parse_io_config({"backend": "dry-run", **ARMED})


@pytest.mark.parametrize("armed", [True, False], ids=["watchdog", "no-watchdog"])
def test_io_process_sigkilled_mid_pulse(sim: SimIoDevice, armed: bool) -> None:
    """SIGKILL the I/O process the moment the module sees a pulse's on-edge: with the watchdog
    the coil is off within max_on_ms; without it, only the restarted process's all-off ends it,
    which takes as long as a restart does (measured and printed, not bounded)."""
    killed = threading.Event()
    pid: list[int] = []

    def kill_on_first_on(t: float, coil: int, on: bool) -> None:
        if on and coil == 0 and not killed.is_set():
            killed.set()
            os.kill(pid[0], signal.SIGKILL)

    extra = ARMED if armed else {"keepalive_ms": 50}
    cfg = tcp_config(sim, pulse_ms=40, **extra)
    with open_outputs(cfg) as out:
        assert out.wait_ready(5)
        pid.append(out.health()["io_pid"])
        sim._on_edge = kill_on_first_on  # the module's side: act on the edge as it lands
        out.pulse(0, ms=40)
        assert killed.wait(3)
        assert wait_for(lambda: sim.coils(0, 1) == [False], 5), "coil left on"
        (t_on, t_off), = pulses(sim.edges(), 0)
        on_ms = 1000 * (t_off - t_on)
        print(f"coil on {on_ms:.0f} ms after its I/O process was killed at its on-edge "
              f"({'watchdog 200 ms' if armed else 'no watchdog'}; max_on_ms 250)")
        assert wait_for(lambda: out.health().get("io_restarts") == 1
                        and out.health()["connected"], 10)
        if armed:
            assert on_ms <= cfg.max_on_ms
            assert sim.watchdog()["expiries"] == 1
            # Re-armed by the new I/O process, just after it connects (health may be read
            # between the two).
            assert wait_for(
                lambda: out.health()["module_watchdog"] == "200 ms, status running", 5
            ), out.health()["module_watchdog"]
        else:
            assert on_ms > cfg.pulse_ms  # nothing but the restart could end it
        sim._on_edge = None


def test_a_hung_io_process_is_killed_by_the_heartbeat_and_replaced(
    sim: SimIoDevice, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.ERROR, logger="vegbot.io"), \
            open_outputs(tcp_config(sim, max_on_ms=20_000)) as out:
        assert out.wait_ready(5)
        out.set(2, True)
        assert out.wait_idle(2)
        hung = out.health()["io_pid"]
        os.kill(hung, signal.SIGSTOP)  # alive, holding its pipe, answering nothing
        try:
            # ready: the new process has been through its first connect and all-off (its
            # health reads connected between the two)
            assert wait_for(lambda: out.health().get("io_restarts") == 1
                            and out.health()["connected"] and out.health()["ready"], 45)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.kill(hung, signal.SIGCONT)
        assert out.health()["io_pid"] != hung
        assert sim.coils(2, 1) == [False]  # the new process started with all off
    assert f"I/O process {hung} has not answered" in caplog.text
