"""The simulated module: a real pymodbus server whose edge log and fault controls work."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import pytest

from firmware_io.bus import DeviceException, LinkError
from firmware_io.modbus_bus import ModbusTcpBus
from firmware_io.simdevice import SimIoDevice
from tests.io_fixtures import sim

__all__ = ["sim"]


def client(dev: SimIoDevice, timeout: float = 0.05) -> ModbusTcpBus:
    host, port = dev.tcp_address
    bus = ModbusTcpBus(host, port, 1, timeout)
    bus.connect()
    return bus


def test_edges_are_changes_with_monotonic_times(sim: SimIoDevice) -> None:
    bus = client(sim)
    try:
        t0 = time.monotonic()
        bus.write_coil(3, True)
        t1 = time.monotonic()
        bus.write_coil(3, True)  # no change: no edge
        bus.write_coils(2, [True, False, True])  # 2 on, 3 off, 4 on
        bus.write_coil(2, False)
        t2 = time.monotonic()
    finally:
        bus.close()
    edges = sim.edges()
    assert [(c, v) for _, c, v in edges] == [(3, True), (2, True), (3, False), (4, True),
                                            (2, False)]
    assert t0 <= edges[0][0] <= t1 <= edges[1][0] <= edges[-1][0] <= t2
    assert sim.coils(0, 5) == [False, False, False, False, True]


def test_answer_exceptions_refuses_and_does_not_write(sim: SimIoDevice) -> None:
    bus = client(sim)
    try:
        sim.answer_exceptions(2)
        with pytest.raises(DeviceException) as ei:
            bus.write_coil(1, True)
        assert ei.value.code == 2 and "illegal data address" in str(ei.value)
        sim.answer_exceptions(None)
        bus.write_coil(1, True)
    finally:
        bus.close()
    assert [(c, v) for _, c, v in sim.edges()] == [(1, True)]


def test_go_silent_means_no_answer_and_no_write(sim: SimIoDevice) -> None:
    bus = client(sim, timeout=0.05)
    try:
        sim.go_silent()
        before = sim.requests
        t = time.monotonic()
        with pytest.raises(LinkError, match="no reply .* within 50 ms"):
            bus.write_coil(0, True)
        assert 0.04 < time.monotonic() - t < 0.5
        assert sim.requests == before + 1 and sim.coils(0, 1) == [False]
        sim.go_silent(False)
        bus.connect()
        bus.write_coil(0, True)
    finally:
        bus.close()
    assert sim.coils(0, 1) == [True]


def test_drop_connections_keeps_outputs(sim: SimIoDevice) -> None:
    bus = client(sim)
    try:
        bus.write_coil(5, True)
        sim.drop_connections()
        with pytest.raises(LinkError):
            bus.write_coil(5, False)
        bus.connect()
        assert bus.read_coils(5, 1) == [True]
    finally:
        bus.close()


def test_stop_drops_outputs_and_restart_is_fresh_on_the_same_port(sim: SimIoDevice) -> None:
    bus = client(sim)
    port = sim.tcp_address[1]
    bus.write_coil(7, True)
    bus.close()
    t = time.monotonic()
    sim.stop()
    assert sim.edges()[-1][1:] == (7, False) and sim.edges()[-1][0] >= t
    with pytest.raises(LinkError, match="connect failed"):
        client(sim)
    sim.restart()
    assert sim.tcp_address[1] == port
    bus = client(sim)
    try:
        assert bus.read_coils(7, 1) == [False]
    finally:
        bus.close()


def test_stop_hold_outputs_keeps_the_table(sim: SimIoDevice) -> None:
    bus = client(sim)
    bus.write_coil(9, True)
    bus.close()
    sim.stop(hold_outputs=True)
    sim.restart()
    bus = client(sim)
    try:
        assert bus.read_coils(9, 1) == [True]
    finally:
        bus.close()
    assert sim.coils(9, 1) == [True]


def test_unknown_unit_id_is_answered_with_an_exception(sim: SimIoDevice) -> None:
    host, port = sim.tcp_address
    bus = ModbusTcpBus(host, port, 7, 0.05)
    bus.connect()
    try:
        with pytest.raises(DeviceException):
            bus.write_coil(0, True)
    finally:
        bus.close()


def test_command_line_prints_edges() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "firmware_io.simdevice", "--tcp", "127.0.0.1:0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        cwd=os.path.dirname(os.path.dirname(__file__)))
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        m = re.search(r"tcp 127\.0\.0\.1:(\d+)", first)
        assert m, first
        bus = ModbusTcpBus("127.0.0.1", int(m.group(1)), 1, 0.5)
        bus.connect()
        bus.write_coil(2, True)
        bus.close()
        assert re.search(r"coil\s+2 ON", proc.stdout.readline())
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
