"""Shared fixtures and helpers for the field-I/O tests (tests/test_io_*.py).

Imported by those modules, not a conftest: `from tests.io_fixtures import ...`. (The check for
leaked threads and processes is in conftest.py and applies to every test.)
"""

from __future__ import annotations

import shutil
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from firmware_io.config import IoConfig, parse_io_config
from firmware_io.simdevice import SimIoDevice


def need(tool: str) -> str:
    path = shutil.which(tool)
    if path is None:
        pytest.skip(f"{tool} is not installed (Debian package {tool}; tools/install.sh "
                    "installs it)")
    return path


@pytest.fixture
def sim() -> Iterator[SimIoDevice]:
    dev = SimIoDevice().start()
    try:
        yield dev
    finally:
        dev.close()


@pytest.fixture
def pty_pair(tmp_path: Path) -> Iterator[Callable[[str], tuple[str, str]]]:
    """Factory: a socat pty pair (two linked serial ports) -> (path_a, path_b)."""
    socat = need("socat")
    procs: list[subprocess.Popen[bytes]] = []

    def make(name: str) -> tuple[str, str]:
        a, b = tmp_path / f"{name}-a", tmp_path / f"{name}-b"
        p = subprocess.Popen(
            [socat, f"pty,raw,echo=0,link={a}", f"pty,raw,echo=0,link={b}"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        procs.append(p)
        deadline = time.monotonic() + 5
        while not (a.exists() and b.exists()):
            if p.poll() is not None or time.monotonic() > deadline:
                err = p.stderr.read().decode() if p.stderr else ""
                pytest.fail(f"socat did not make a pty pair: {err.strip()}")
            time.sleep(0.01)
        return str(a), str(b)

    try:
        yield make
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            if p.stderr:
                p.stderr.close()


def tcp_config(dev: SimIoDevice, **overrides: Any) -> IoConfig:
    host, port = dev.tcp_address
    table: dict[str, Any] = {"backend": "tcp", "host": host, "port": port,
                             "lanes": [0, 1, 2, 3]}
    table.update(overrides)
    return parse_io_config(table)


def pulses(edges: list[tuple[float, int, bool]], coil: int) -> list[tuple[float, float]]:
    """(t_on, t_off) of each on-span of one coil in an edge log; an unclosed span is left out."""
    spans: list[tuple[float, float]] = []
    on: float | None = None
    for t, c, v in edges:
        if c != coil:
            continue
        if v and on is None:
            on = t
        elif not v and on is not None:
            spans.append((on, t))
            on = None
    return spans


class ManualClock:
    """A monotonic clock that moves only when told to, for the writer's timing tests: each step
    wakes the writers attached and waits until they have written everything due, so what they
    wrote and when (on this clock) does not depend on how busy the machine is."""

    def __init__(self, start: float = 1000.0) -> None:
        self.t = start
        self._writers: list[Any] = []

    def __call__(self) -> float:
        return self.t

    def attach(self, writer: Any) -> None:
        self._writers.append(writer)
        self.settle()

    def settle(self) -> None:
        for w in self._writers:
            w.wake()
            assert w.wait_settled(5.0), "the writer did not settle"

    def run(self, seconds: float, step: float = 0.001) -> None:
        """Advance by `seconds` in steps of `step`, letting the writers catch up at each."""
        end = self.t + seconds
        while self.t < end:
            self.t = min(self.t + step, end)
            self.settle()


def wait_for(cond: Callable[[], bool], timeout: float, step: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return cond()


def mbpoll_coils(args: list[str], count: int) -> list[int]:
    """Run Debian's mbpoll once (0-based coil addresses) and parse `[n]: v` lines."""
    exe = need("mbpoll")
    out = subprocess.run([exe, "-0", "-1", "-t", "0", "-r", "0", "-c", str(count), *args],
                         capture_output=True, text=True, timeout=20)
    values: dict[int, int] = {}
    for line in out.stdout.splitlines():
        line = line.strip()
        if line.startswith("[") and "]:" in line:
            idx, val = line[1:].split("]:", 1)
            values[int(idx)] = int(val.strip())
    if len(values) != count:
        raise AssertionError(f"mbpoll gave {values} (rc {out.returncode}): "
                             f"{out.stdout[-400:]} {out.stderr[-400:]}")
    return [values[i] for i in range(count)]
