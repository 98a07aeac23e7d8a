"""The twin's simulated I/O module in a process of its own, as a real module is a device of its
own: the belt loop's rendering and pipeline would otherwise hold the interpreter while a Modbus
request waits. It serves Modbus TCP on a free loopback port and reports every coil edge, on the
system-wide monotonic clock, to its parent.

    child:  python -m daemon.sim.module_host --coils N
            stdout: "port P" once, then "edge T COIL 0|1" per coil change, and "synced N"
            for each "sync N" line on stdin; exits on stdin EOF

The edges come through a pipe and a reader thread, so at any moment the parent may not yet have
the last few. `sync()` asks the module and waits for its answer: every edge the module made
before it read the request is then in hand (the twin judges a jet crossing only with those).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
from typing import IO

from firmware_io.simdevice import SimIoDevice

Edge = tuple[float, int, bool]


class ModuleHost:
    """Parent side: start the module process, and collect its edges in a reader thread."""

    def __init__(self, coils: int, priority: int = 0, start_timeout_s: float = 20.0) -> None:
        """priority: SCHED_FIFO for the module's process (0: the normal scheduler), standing in
        for a device with a CPU of its own, as tools/bench_io.py's does."""
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "daemon.sim.module_host", "--coils", str(coils),
             "--priority", str(priority)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self._proc.stdout is not None
        self._lock = threading.Condition()
        self._edges: list[Edge] = []
        self._asked = 0  # sync requests sent
        self._synced = 0  # the last one answered
        self.sync_timeouts = 0
        ready = threading.Event()
        self.port = 0
        self._reader = threading.Thread(target=self._read, args=(self._proc.stdout, ready),
                                        name="vegbot-twin-module", daemon=True)
        self._reader.start()
        if not ready.wait(start_timeout_s):
            self.close()
            raise RuntimeError(f"simulated I/O module process gave no port in "
                               f"{start_timeout_s:g} s")

    def _read(self, out: IO[str], ready: threading.Event) -> None:
        for line in out:
            part = line.split()
            if part[:1] == ["port"]:
                self.port = int(part[1])
                ready.set()
            elif part[:1] == ["edge"] and len(part) == 4:
                with self._lock:
                    self._edges.append((float(part[1]), int(part[2]), part[3] == "1"))
            elif part[:1] == ["synced"] and len(part) == 2:
                with self._lock:
                    self._synced = int(part[1])
                    self._lock.notify_all()

    def edges(self) -> list[Edge]:
        """Every coil change so far, as (time.monotonic(), coil, value), oldest first."""
        with self._lock:
            return list(self._edges)

    def sync(self, timeout_s: float = 0.5) -> list[Edge]:
        """Every coil change the module made before now (edges() may lag behind by a few).
        After timeout_s without an answer, what has come so far (counted in sync_timeouts)."""
        assert self._proc.stdin is not None
        with self._lock:
            self._asked += 1
            n = self._asked
        self._proc.stdin.write(f"sync {n}\n")
        self._proc.stdin.flush()
        with self._lock:
            if not self._lock.wait_for(lambda: self._synced >= n, timeout_s):
                self.sync_timeouts += 1
            return list(self._edges)

    def close(self) -> None:
        if self._proc.stdin is not None:
            self._proc.stdin.close()
        try:
            self._proc.wait(5.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._reader.join(2.0)


def main() -> int:
    ap = argparse.ArgumentParser(prog="python -m daemon.sim.module_host")
    ap.add_argument("--coils", type=int, default=8)
    ap.add_argument("--priority", type=int, default=0)
    a = ap.parse_args()
    if a.priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(a.priority))
        except OSError as e:
            print(f"module_host: SCHED_FIFO {a.priority} refused ({e}); normal scheduler",
                  file=sys.stderr)
    lock = threading.Lock()

    def edge(t: float, coil: int, on: bool) -> None:
        with lock:
            print(f"edge {t:.6f} {coil} {int(on)}", flush=True)

    dev = SimIoDevice(tcp=("127.0.0.1", 0), coils=a.coils, on_edge=edge).start()
    print(f"port {dev.tcp_address[1]}", flush=True)
    try:
        for line in sys.stdin:  # until the parent closes the pipe, or dies
            part = line.split()
            if part[:1] == ["sync"] and len(part) == 2:
                with lock:  # after every edge already printed
                    print(f"synced {part[1]}", flush=True)
    finally:
        dev.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
