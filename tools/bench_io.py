#!/usr/bin/env python3
"""Field-I/O benchmark: write-coil round trip and scheduled-pulse timing, from the module's log.

    .venv/bin/python tools/bench_io.py [--trials 3] [--no-rtu] [--json FILE]

Measures, each over several trials (the median of the trials is printed, the trials in []):
  - write_coil round trip p50/p99 on loopback TCP, and over a socat pty pair at 115200 baud;
  - the timing of scheduled pulses: on-edge error (edge time the module logged minus the time
    asked for) and width error (logged width minus asked width), idle and with CPU load
    beside it: one busy process per CPU, or one pure-Python thread inside the same process.
The simulated module runs in its own process, as a real module is its own machine; edge times
are time.monotonic() on both sides (one system-wide clock on Linux).
Goals from issue 3, for loopback TCP under CPU load: on-edge p99 <= 3 ms, width within +-2 ms.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import multiprocessing as mp
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from firmware_io.config import parse_io_config
from firmware_io.modbus_bus import ModbusRtuBus, ModbusTcpBus
from firmware_io.outputs import open_outputs
from firmware_io.simdevice import SimIoDevice

LANES = 4
WIDTH_MS = 20.0
DEVICE_RT: list[bool] = []  # per simulated module started: did it get SCHED_FIFO?


# ---- the module, in a child process ---------------------------------------------------

def _device_main(conn: Connection, serial_path: str | None) -> None:
    # The module stands in for hardware with its own CPU: keep the load off it where we may
    # (threads created after this inherit it), so the numbers are the host side's.
    rt = False
    with contextlib.suppress(OSError):
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
        rt = True
    dev = SimIoDevice(tcp=None if serial_path else ("127.0.0.1", 0),
                      serial=[serial_path] if serial_path else [], baudrate=115200).start()
    conn.send((None if serial_path else dev.tcp_address, rt))
    while (cmd := conn.recv()) != "stop":
        if cmd == "edges":
            conn.send(dev.edges())
    dev.close()
    conn.send("stopped")


@contextmanager
def device(serial_path: str | None = None) -> Iterator[tuple[Any, Callable[[], list[Any]]]]:
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_device_main, args=(child, serial_path), daemon=True)
    proc.start()
    addr, rt = parent.recv()
    DEVICE_RT.append(rt)

    def edges() -> list[Any]:
        parent.send("edges")
        return list(parent.recv())

    try:
        yield addr, edges
    finally:
        parent.send("stop")
        parent.recv()
        proc.join(5)


@contextmanager
def pty_pair() -> Iterator[tuple[str, str]]:
    socat = shutil.which("socat")
    if socat is None:
        raise SystemExit("bench_io: socat is not installed (tools/install.sh installs it)")
    with tempfile.TemporaryDirectory() as d:
        a, b = Path(d, "a"), Path(d, "b")
        p = subprocess.Popen([socat, f"pty,raw,echo=0,link={a}", f"pty,raw,echo=0,link={b}"])
        # socat is the wire here (a USB adapter and a cable on the belt): keep the load off it.
        with contextlib.suppress(OSError):
            os.sched_setscheduler(p.pid, os.SCHED_FIFO, os.sched_param(20))
        try:
            deadline = time.monotonic() + 5
            while not (a.exists() and b.exists()):
                if p.poll() is not None or time.monotonic() > deadline:
                    raise SystemExit("bench_io: socat did not make a pty pair")
                time.sleep(0.01)
            yield str(a), str(b)
        finally:
            p.terminate()
            p.wait(5)


# ---- load -----------------------------------------------------------------------------

@contextmanager
def load(kind: str) -> Iterator[None]:
    if kind == "idle":
        yield
        return
    if kind == "procs":
        code = "while True: pass"
        procs = [subprocess.Popen([sys.executable, "-c", code])
                 for _ in range(os.cpu_count() or 1)]
        try:
            time.sleep(0.3)
            yield
        finally:
            for p in procs:
                p.kill()
                p.wait()
        return
    stop = threading.Event()

    def spin() -> None:  # pure Python: holds the GIL except at the interpreter's switches
        x = 0
        while not stop.is_set():
            x += 1

    th = threading.Thread(target=spin, daemon=True)
    th.start()
    try:
        time.sleep(0.1)
        yield
    finally:
        stop.set()
        th.join()


LOADS = {"idle": "idle", "procs": f"{os.cpu_count()} CPU-burner processes",
         "thread": "1 pure-Python thread in-process"}


# ---- measurements ---------------------------------------------------------------------

def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, round(q / 100 * len(s) + 0.5) - 1))]


def round_trips(bus: Any, n: int) -> dict[str, float]:
    bus.connect()
    rtts = []
    try:
        for i in range(n + 20):
            t = time.perf_counter()
            bus.write_coil(i % LANES, i % 2 == 0)
            if i >= 20:  # the first few warm both ends up
                rtts.append((time.perf_counter() - t) * 1000)
        bus.write_coils(0, [False] * LANES)
    finally:
        bus.close()
    return {"p50": pct(rtts, 50), "p99": pct(rtts, 99)}


def pulse_timing(io_table: dict[str, Any], edges: Callable[[], list[Any]], n: int,
                 spacing_s: float) -> dict[str, float]:
    out = open_outputs(parse_io_config(io_table))
    try:
        if not out.wait_ready(10):
            raise SystemExit(f"bench_io: module not ready: {out.health()}")
        for i in range(30):  # warm-up: let the writer measure the bus latency it leads by
            out.pulse(i % LANES, ms=5, at=time.monotonic() + 0.01)
            time.sleep(0.005)
        out.wait_idle(2)
        before = out.health()
        t0 = time.monotonic() + 0.1
        asked = [(t0 + i * spacing_s, i % LANES) for i in range(n)]
        for at, lane in asked:
            out.pulse(lane, ms=WIDTH_MS, at=at)
        out.wait_idle(n * spacing_s + 5)
        h = out.health()
    finally:
        out.close()
    spans: dict[int, list[tuple[float, float]]] = {c: [] for c in range(LANES)}
    open_at: dict[int, float] = {}
    for t, c, v in edges():
        if t < t0 - 0.05:
            continue
        if v:
            open_at[c] = t
        elif c in open_at:
            spans[c].append((open_at.pop(c), t))
    on_err, w_err = [], []
    missing = 0
    window = LANES * spacing_s / 2  # nearer to this pulse than to the lane's next one
    for at, lane in asked:
        match = next((sp for sp in spans[lane] if abs(sp[0] - at) < window), None)
        if match is None:
            missing += 1  # skipped as late, or its write failed: counted, not timed
            continue
        spans[lane].remove(match)
        on_err.append((match[0] - at) * 1000)
        w_err.append((match[1] - match[0]) * 1000 - WIDTH_MS)
    if not on_err:
        raise SystemExit("bench_io: no pulse reached the module")
    return {
        "on_p50": statistics.median(on_err), "on_abs_p99": pct([abs(e) for e in on_err], 99),
        "on_abs_max": max(abs(e) for e in on_err),
        "width_p50": statistics.median(w_err), "width_abs_p99": pct([abs(e) for e in w_err], 99),
        "width_abs_max": max(abs(e) for e in w_err),
        "failed": float(sum(h[k] - before[k] for k in ("failed_writes", "late_skipped"))),
        "missing": float(missing),
        "lead_ms": h["lead_ms"],
    }


# (link, load, writer's realtime_priority); 0 = the default, the normal scheduler.
SCENARIOS = (("tcp", "idle", 0), ("tcp", "procs", 0), ("tcp", "thread", 0), ("tcp", "procs", 10),
             ("rtu", "idle", 0), ("rtu", "procs", 10))


def trial(args: argparse.Namespace) -> dict[str, dict[str, float]]:
    res: dict[str, dict[str, float]] = {}
    lanes = list(range(LANES))
    with device() as (addr, edges):
        res["rtt_tcp"] = round_trips(ModbusTcpBus(addr[0], addr[1], 1, 0.5), args.writes)
        table = {"backend": "tcp", "host": addr[0], "port": addr[1], "lanes": lanes,
                 "max_duty": 1.0}
        for link, kind, prio in SCENARIOS:
            if link == "tcp":
                with load(kind):
                    res[f"pulse_tcp_{kind}_{prio}"] = pulse_timing(
                        {**table, "realtime_priority": prio}, edges, args.pulses, args.spacing)
    if not args.no_rtu:
        with pty_pair() as (a, b), device(a) as (_, edges):
            res["rtt_rtu"] = round_trips(ModbusRtuBus(b, 115200, "N", 1, 1, 0.5), args.rtu_writes)
            table = {"backend": "rtu", "device": b, "baudrate": 115200, "parity": "N",
                     "lanes": lanes, "max_duty": 1.0}
            for link, kind, prio in SCENARIOS:
                if link == "rtu":
                    with load(kind):
                        res[f"pulse_rtu_{kind}_{prio}"] = pulse_timing(
                            {**table, "realtime_priority": prio}, edges, args.pulses,
                            args.spacing)
    return res


def fmt(trials: list[dict[str, dict[str, float]]], key: str, field: str, sign: bool = False
        ) -> str:
    vals = [t[key][field] for t in trials]
    f = "{:+.2f}" if sign else "{:.2f}"
    each = " ".join(f.format(v) for v in vals)
    return f"{f.format(statistics.median(vals))} ms [{each}]"


def report(trials: list[dict[str, dict[str, float]]], args: argparse.Namespace) -> bool:
    from importlib.metadata import version

    print(f"vegbot field-I/O benchmark: pymodbus {version('pymodbus')}, Python "
          f"{platform.python_version()}, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.2f} at the end")
    print(f"median of {len(trials)} trials [each trial]")
    if all(DEVICE_RT):
        print("the simulated module runs at SCHED_FIFO 20: it stands in for hardware with its "
              "own CPU, so the load is not put on it\n")
    else:
        print("NOTE: the simulated module could not get a real-time priority (needs "
              "CAP_SYS_NICE): the load falls on it too, and its edge times suffer\n")
    for key, what, n in (("rtt_tcp", "loopback TCP", args.writes),
                         ("rtt_rtu", "socat pty pair, RTU 115200 8N1", args.rtu_writes)):
        if key in trials[0]:
            print(f"write_coil round trip, {what}, {n} writes:")
            print(f"  p50 {fmt(trials, key, 'p50')}   p99 {fmt(trials, key, 'p99')}")
    print(f"\nscheduled pulses, {args.pulses} x {WIDTH_MS:g} ms, one every "
          f"{args.spacing * 1000:g} ms over {LANES} lanes, times from the module's edge log:")
    for key in trials[0]:
        if not key.startswith("pulse_"):
            continue
        _, link, kind, prio = key.split("_")
        sched = f"writer SCHED_FIFO {prio}" if prio != "0" else "writer at normal priority"
        print(f"  {link.upper()}, {LOADS[kind]}, {sched}:")
        print(f"    on-edge error  p50 {fmt(trials, key, 'on_p50', True)}  |err| p99 "
              f"{fmt(trials, key, 'on_abs_p99')}  max {fmt(trials, key, 'on_abs_max')}")
        print(f"    width error    p50 {fmt(trials, key, 'width_p50', True)}  |err| p99 "
              f"{fmt(trials, key, 'width_abs_p99')}  max {fmt(trials, key, 'width_abs_max')}")
        failed = sum(t[key]["failed"] for t in trials)
        missing = sum(t[key]["missing"] for t in trials)
        if failed or missing:
            print(f"    pulses missing from the edge log: {missing:g} of "
                  f"{args.pulses * len(trials)}; failed writes or late skips: {failed:g}")
    print()
    met = True
    for prio in ("0", "10"):
        key = f"pulse_tcp_procs_{prio}"
        on99 = statistics.median(t[key]["on_abs_p99"] for t in trials)
        wmax = statistics.median(t[key]["width_abs_max"] for t in trials)
        ok = on99 <= 3.0 and wmax <= 2.0
        met = met and (ok or prio == "0")
        print(f"goal, loopback TCP with CPU-burner processes, realtime_priority = {prio}: "
              f"on-edge p99 {on99:.2f} ms (<= 3), widest width error {wmax:.2f} ms (<= 2): "
              f"{'MET' if ok else 'NOT MET'}")
    return met


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--writes", type=int, default=2000, help="TCP round trips per trial")
    ap.add_argument("--rtu-writes", type=int, default=300, help="RTU round trips per trial")
    ap.add_argument("--pulses", type=int, default=100, help="pulses per scenario and trial")
    # Wider than a pulse, so one lane's off-edge never queues behind the next lane's on-edge.
    ap.add_argument("--spacing", type=float, default=0.025, help="seconds between pulses")
    ap.add_argument("--no-rtu", action="store_true", help="skip the socat/RTU parts")
    ap.add_argument("--json", metavar="FILE", help="also write the raw numbers here")
    ap.add_argument("--verbose", action="store_true", help="show vegbot.io warnings")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING if args.verbose else logging.ERROR,
                        format="%(name)s: %(message)s")
    trials = [trial(args) for _ in range(args.trials)]
    ok = report(trials, args)
    if args.json:
        Path(args.json).write_text(json.dumps(trials, indent=1))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
