"""The closed-loop twin end to end, short: both cameras rendered live, the whole pipeline with
its learner, the jets on a Modbus module in its own process; what the air hits leaves the belt,
so the posterior camera never sees it and it never becomes a training label."""

from __future__ import annotations

import os
import threading
from pathlib import Path

from daemon.sim.loop import LoopOptions, realtime_refused, run_loop
from daemon.sim.module_host import ModuleHost
from firmware_io.modbus_bus import ModbusTcpBus


def test_twin_removes_what_the_jets_hit_and_the_daemon_sees_it_gone(tmp_path: Path) -> None:
    # Active mode at a threshold near 0: every object the first model judges is fired at, so
    # a short run has many pulses (the trust gate is tools/twin_loop.py's story, minutes long).
    opts = LoopOptions(minutes=0.75, mode="active", threshold=1e-6, change_to=None)
    r = run_loop(opts, tmp_path)
    assert r.jet_stats is not None
    fired = list(r.fired.values())
    assert len(fired) >= 10, r.report()
    hit = [oid for oid in fired if oid is not None and any(o.id == oid and o.jetted
                                                          for o in r.objects)]
    # How many hit depends on how late a loaded machine delivers (tools/twin_loop.py measures
    # it); that the chain works does not: most pulses take their object.
    assert len(hit) >= 0.5 * len(fired), r.report()
    # The daemon's own view: fired objects gone at the posterior view are withheld from
    # learning (jetted); one still seen there is a jet miss. Its count matches the truth's.
    s = r.jet_stats
    assert s.fired == len(fired)
    # (Those that crossed the jet in the last seconds were never due at the posterior view.)
    due = [oid for oid in hit if next(o for o in r.objects if o.id == oid).jet_t
           < r.seconds - 4.0]
    assert s.jetted >= len(due), r.report()
    assert s.jet_misses <= len(fired) - len(hit) + 2, r.report()
    # The air took them before the worker: none of them is a worker's pick.
    assert not any(o.jetted and o.id in r.worker_t for o in r.objects)
    errors = [p.error_ms for p in r.pulses if p.error_ms is not None]
    assert errors and sorted(abs(e) for e in errors)[len(errors) // 2] < 5.0, r.report()


def test_module_sync_holds_every_edge_the_module_made() -> None:
    # The edges come through a pipe and a reader thread; the twin judges a jet crossing only
    # after sync(), which must hold the edge of a write the module has already acknowledged.
    host = ModuleHost(coils=4)
    try:
        bus = ModbusTcpBus("127.0.0.1", host.port, 1, 1.0)
        bus.connect()
        try:
            for i in range(30):
                bus.write_coil(i % 4, i % 8 < 4)
                assert len(host.sync()) == i + 1, i
        finally:
            bus.close()
        assert host.sync_timeouts == 0
    finally:
        host.close()


def test_realtime_probe_says_why_and_leaves_the_caller_alone() -> None:
    assert realtime_refused(0) is None
    why = realtime_refused(100)  # above SCHED_FIFO's 99: refused everywhere
    assert why is not None and "nvalid" in why
    before = os.sched_getscheduler(0)
    realtime_refused(10)  # granted or not, only the probe's own thread may change
    assert os.sched_getscheduler(0) == before
    seen: list[int] = []
    t = threading.Thread(target=lambda: seen.append(os.sched_getscheduler(0)))
    t.start()
    t.join()
    assert seen == [before]
