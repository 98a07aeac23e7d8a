"""The I/O process: coils go off when the daemon dies, and a dead I/O process is replaced."""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from firmware_io.outputs import open_outputs
from firmware_io.simdevice import SimIoDevice
from tests.io_fixtures import pulses, sim, tcp_config, wait_for

__all__ = ["sim"]
REPO = Path(__file__).resolve().parent.parent


def gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@contextlib.contextmanager
def daemon_holding_a_coil(
    sim: SimIoDevice, lane: int, before_print: str = ""
) -> Iterator[tuple[subprocess.Popen[str], int]]:
    """A throwaway daemon process that opens the outputs, turns `lane` on and waits; yields it
    and its I/O process's pid, and makes sure it is gone afterwards."""
    host, port = sim.tcp_address
    script = textwrap.dedent(f"""
        import os, time
        from firmware_io.config import parse_io_config
        from firmware_io.outputs import open_outputs
        out = open_outputs(parse_io_config({{"backend": "tcp", "host": "{host}",
                                             "port": {port}, "lanes": [0, 1],
                                             "max_on_ms": 20000, "pulse_ms": 20}}))
        assert out.wait_ready(5)
        out.set({lane}, True)
        out.wait_idle(5)
    """) + textwrap.dedent(before_print) + textwrap.dedent("""
        print(out.health()["io_pid"], flush=True)
        time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True,
                            cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)})
    try:
        assert proc.stdout is not None
        yield proc, int(proc.stdout.readline())
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if proc.stdout:
            proc.stdout.close()


def test_kill_9_of_the_daemon_still_ends_its_pulse(sim: SimIoDevice) -> None:
    with daemon_holding_a_coil(sim, lane=1) as (proc, io_pid):
        assert sim.coils(1, 1) == [True]
        t = time.monotonic()
        proc.send_signal(signal.SIGKILL)  # no close(), no atexit: the daemon just vanishes
        proc.wait(5)
        assert wait_for(lambda: sim.coils(1, 1) == [False], 3), "coil left on"
        assert time.monotonic() - t < 2
        assert wait_for(lambda: gone(io_pid), 5), "the I/O process outlived its daemon"


def test_a_dead_io_process_is_replaced(sim: SimIoDevice,
                                       caplog: pytest.LogCaptureFixture) -> None:
    cfg = tcp_config(sim, max_on_ms=20_000)
    with open_outputs(cfg) as out:
        assert out.wait_ready(3)
        out.set(2, True)
        assert out.wait_idle(2)
        first = out.health()["io_pid"]
        with caplog.at_level(logging.ERROR, logger="vegbot.io"):
            os.kill(first, signal.SIGKILL)
            # ready: the new process has been through its first connect and all-off
            assert wait_for(lambda: out.health().get("io_restarts") == 1
                            and out.health()["connected"] and out.health()["ready"], 5)
        assert out.health()["io_pid"] != first
        assert "exited unexpectedly" in caplog.text
        # The new process starts by writing every lane off, then works as before.
        assert sim.coils(2, 1) == [False]
        out.pulse(0, ms=30)
        assert out.wait_idle(2)
    (on, off), = pulses(sim.edges(), 0)
    assert abs((off - on) * 1000 - 30) < 15


def test_daemon_death_is_noticed_when_a_forked_child_keeps_the_pipe(sim: SimIoDevice) -> None:
    fork = """
        if os.fork() == 0:  # like a multiprocessing "fork" worker: inherits every fd
            time.sleep(8)
            os._exit(0)
    """
    with daemon_holding_a_coil(sim, lane=0, before_print=fork) as (proc, io_pid):
        assert sim.coils(0, 1) == [True]
        proc.send_signal(signal.SIGKILL)
        proc.wait(5)
        assert wait_for(lambda: sim.coils(0, 1) == [False], 3), "coil left on"
        assert wait_for(lambda: gone(io_pid), 5)
