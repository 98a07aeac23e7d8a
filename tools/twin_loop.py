"""The closed-loop twin with both cameras, in real time (daemon/sim/loop.py): the gate, the
jets, the worker's picks and a task change, with the numbers docs/jets.md reports.

    .venv/bin/python tools/twin_loop.py [--minutes 10] [--seed 0] [--task 1] [--change-to 2]
        [--no-change] [--speed-changes] [--worker-error 0.02] [--change-after-open-s 90] [--fps 15]
        [--px-per-cm 6 --frame-size 320x240]
        [--realtime-priority 10] [--module-priority 20] [--state-dir DIR]

The priorities are asked for as a packhouse unit grants them (systemd/vegbot.service:
LimitRTPRIO=10); where they are refused the run says so in one line and goes on without.
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
from pathlib import Path

from daemon.sim.loop import LoopOptions, run_loop


def main() -> None:
    d = LoopOptions()
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=d.minutes)
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--task", type=int, default=d.task)
    ap.add_argument("--change-to", type=int, default=d.change_to)
    ap.add_argument("--no-change", action="store_true")
    ap.add_argument("--speed-changes", action="store_true",
                    help="the belt's speed varies 30-70 cm/s with ramps and 2-8 s stops")
    ap.add_argument("--worker-error", type=float, default=d.worker_error)
    ap.add_argument("--change-after-open-s", type=float, default=d.change_after_open_s)
    ap.add_argument("--fps", type=float, default=d.fps)
    ap.add_argument("--px-per-cm", type=float, default=d.px_per_cm,
                    help="image scale of both cameras; with --frame-size (the view's width in cm "
                    "is the frame's width over this)")
    ap.add_argument("--frame-size", default=f"{d.width}x{d.height}", metavar="WxH")
    ap.add_argument("--realtime-priority", type=int, default=d.realtime_priority,
                    help="SCHED_FIFO priority of the I/O process ([io] realtime_priority; "
                    "0: the normal scheduler)")
    ap.add_argument("--module-priority", type=int, default=d.module_priority,
                    help="SCHED_FIFO priority of the simulated module's process (it stands in "
                    "for hardware with its own CPU)")
    ap.add_argument("--state-dir", type=Path)
    a = ap.parse_args()
    try:
        width, height = (int(v) for v in a.frame_size.lower().split("x"))
    except ValueError:
        ap.error(f"--frame-size: {a.frame_size!r} is not WxH")
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr,
                        format="%(asctime)s %(name)s: %(message)s")
    opts = LoopOptions(minutes=a.minutes, seed=a.seed, task=a.task, fps=a.fps,
                       change_to=None if a.no_change else a.change_to,
                       worker_error=a.worker_error, speed_changes=a.speed_changes,
                       change_after_open_s=a.change_after_open_s,
                       realtime_priority=a.realtime_priority,
                       module_priority=a.module_priority, px_per_cm=a.px_per_cm,
                       width=width, height=height)
    with tempfile.TemporaryDirectory(prefix="vegbot-twin-") as tmp:
        state = a.state_dir if a.state_dir is not None else Path(tmp)
        state.mkdir(parents=True, exist_ok=True)
        r = run_loop(opts, state, say=lambda s: print(s, flush=True))
    for line in r.report():
        print(line)


if __name__ == "__main__":
    main()
