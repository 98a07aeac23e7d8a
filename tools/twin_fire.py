"""The jets' twin in real time: fire-time error and hits on the simulated belt (see
daemon/sim/twin.py for what is real and what is replaced).

    .venv/bin/python tools/twin_fire.py [--minutes 1] [--speed-changes] [--seed 0]
        [--distance-cm 40] [--realtime-priority 0]
"""

from __future__ import annotations

import argparse
import os

from daemon.config import parse_config
from daemon.sim.scenario import SimOptions
from daemon.sim.twin import run_twin


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--task", type=int, default=1)
    ap.add_argument("--speed-changes", action="store_true")
    ap.add_argument("--distance-cm", type=float, default=40.0)
    ap.add_argument("--realtime-priority", type=int, default=0)
    ap.add_argument("--module-priority", type=int, default=0,
                    help="SCHED_FIFO priority for this process, which hosts the simulated "
                    "module: it stands in for hardware with its own CPU (as in bench_io)")
    a = ap.parse_args()
    if a.module_priority:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(a.module_priority))
    cfg = parse_config({
        "belt": {"speed_cm_s": 50.0},
        "cameras": {"fps": 30.0, "distance_cm": 90.0, "px_per_cm": 12.0,
                    "anterior": {"source": "-"}, "posterior": {"source": "-"}},
        "io": {"backend": "sim", "realtime_priority": a.realtime_priority},
        "jets": {"mode": "active", "distance_cm": a.distance_cm},
    })
    opts = SimOptions(minutes=a.minutes, seed=a.seed, task=a.task,
                      speed_changes=a.speed_changes)
    print(f"{a.minutes:g} min, seed {a.seed}, task {a.task}, "
          f"{'speed changes and stops' if a.speed_changes else 'constant 50 cm/s'}, jets at "
          f"{a.distance_cm:g} cm, one lane")
    for line in run_twin(opts, cfg).lines():
        print(line)


if __name__ == "__main__":
    main()
