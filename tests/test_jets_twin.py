"""The jets' twin end to end, short: the simulated belt in real time, the schedule, the I/O
process and a simulated Modbus module; every object fired at is hit, nothing else is."""

from __future__ import annotations

from daemon.config import parse_config
from daemon.sim.scenario import SimOptions
from daemon.sim.twin import run_twin


def test_twin_fires_on_time_and_hits_what_it_fires_at() -> None:
    cfg = parse_config({
        "belt": {"speed_cm_s": 50.0},
        "cameras": {"fps": 30.0, "distance_cm": 90.0, "px_per_cm": 12.0,
                    "anterior": {"source": "-"}, "posterior": {"source": "-"}},
        # the I/O process at real-time priority, as docs/io.md advises (a warning without
        # CAP_SYS_NICE): on a saturated test machine a normal-priority writer runs late
        "io": {"backend": "sim", "realtime_priority": 10},
        "jets": {"mode": "active", "distance_cm": 40.0, "audit_fraction": 0.0},
    })
    # seed 0, task 6: several targets within the first 25 s
    r = run_twin(SimOptions(minutes=25 / 60, seed=0, task=6), cfg)
    assert r.targets >= 3 and r.committed == r.targets, r.lines()
    assert r.fired_hit == r.committed and r.targets_hit == r.targets, r.lines()
    assert r.non_targets_hit == 0, r.lines()
    # at constant speed the plan itself is exact; what is left is the I/O path on a busy host
    assert max(abs(x) for x in r.planned_ms) < 0.5, r.planned_ms
