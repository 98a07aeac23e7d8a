"""Outputs over Modbus RTU, through socat pty pairs (a serial line with nothing on it but us)."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from firmware_io.config import IoConfig, parse_io_config
from firmware_io.outputs import Outputs, open_outputs
from firmware_io.simdevice import SimIoDevice
from tests.io_fixtures import mbpoll_coils, pty_pair, pulses, wait_for

__all__ = ["pty_pair"]

PairFactory = Callable[[str], tuple[str, str]]


def rtu_config(path: str, **overrides: Any) -> IoConfig:
    table: dict[str, Any] = {"backend": "rtu", "device": path, "baudrate": 115200,
                             "parity": "N", "lanes": [0, 1, 2, 3], "reconnect_min_ms": 10,
                             "reconnect_max_ms": 100}
    table.update(overrides)
    return parse_io_config(table, check_paths=True)


@pytest.fixture
def line(pty_pair: PairFactory) -> Iterator[tuple[SimIoDevice, str]]:
    """A module on one end of a pty pair; vegbot gets the other end."""
    a, b = pty_pair("line")
    dev = SimIoDevice(tcp=None, serial=[a], baudrate=115200).start()
    try:
        yield dev, b
    finally:
        dev.close()


def test_rtu_pulses_and_all_off_at_start_and_stop(line: tuple[SimIoDevice, str]) -> None:
    dev, path = line
    with open_outputs(rtu_config(path)) as out:
        assert out.wait_ready(3), out.health()
        assert dev.coils(0, 4) == [False] * 4
        out.pulse(1, ms=40)
        out.pulse(3, ms=20)
        assert out.wait_idle(3)
        h = out.health()
    assert h["failed_writes"] == 0 and h["round_trip_ms"] is not None
    (on1, off1), = pulses(dev.edges(), 1)
    (on3, off3), = pulses(dev.edges(), 3)
    assert abs((off1 - on1) * 1000 - 40) < 10 and abs((off3 - on3) * 1000 - 20) < 10
    assert dev.coils(0, 4) == [False] * 4


def test_mbpoll_reads_back_over_rtu(pty_pair: PairFactory) -> None:
    a1, b1 = pty_pair("vegbot")
    a2, b2 = pty_pair("mbpoll")
    # One module, two serial ports on one coil table: vegbot on one, mbpoll on the other.
    with SimIoDevice(tcp=None, serial=[a1, a2], baudrate=115200).start():
        with open_outputs(rtu_config(b1, max_on_ms=20_000, pulse_ms=20)) as out:
            assert out.wait_ready(3), out.health()
            out.set(0, True)
            out.set(2, True)
            assert out.wait_idle(3)
            args = ["-m", "rtu", "-b", "115200", "-P", "none", "-a", "1", "-o", "1", b2]
            assert mbpoll_coils(args, 4) == [1, 0, 1, 0]
        assert mbpoll_coils(args, 4) == [0, 0, 0, 0]


def test_silent_line_is_one_outage(line: tuple[SimIoDevice, str],
                                   caplog: pytest.LogCaptureFixture) -> None:
    dev, path = line
    caplog.set_level(logging.INFO, logger="vegbot.io")
    with open_outputs(rtu_config(path)) as out:
        assert out.wait_ready(3)
        dev.go_silent()
        for i in range(8):
            out.pulse(i % 4, ms=10)
        assert wait_for(lambda: out.health()["in_outage"], 2)
        assert "no reply" in out.health()["last_error"]
        dev.go_silent(False)
        assert wait_for(lambda: out.health()["connected"], 3)
    events = [getattr(r, "IO_EVENT", None) for r in caplog.records]
    assert events.count("outage_start") == 1 and events.count("outage_end") == 1


def test_unplugged_adapter_is_an_outage(tmp_path: Path) -> None:
    cfg = parse_io_config({"backend": "rtu", "device": str(tmp_path / "ttyUSB9"),
                           "lanes": [0]})
    out: Outputs = open_outputs(cfg)
    try:
        assert out.wait_ready(2) is False
        h = out.health()
        assert "serial device does not exist" in h["last_error"] and h["outages"] == 1
    finally:
        out.close()
