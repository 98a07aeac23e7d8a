"""CPU share per process of the live daemon: `vegbot run` on recorded footage played at its real
rate (two cameras at 30 fps), sampled from /proc over a window once the learner has a model.

    .venv/bin/python tools/bench_live.py --config CLIP/scene.toml [--warmup 30] [--window 60]

Prints, per process (the daemon and its learner child), the CPU seconds per wall second
over the window, and the daemon's last STATUS-like log line."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK  # utime + stime


def children(pid: int) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                ppid = int((p / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            if ppid == pid:
                out.append(int(p.name))
    return out


def name_of(pid: int) -> str:
    cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    if "resource_tracker" in cmd:
        return "resource tracker"
    return "learner" if "multiprocessing" in cmd else cmd[:60]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--config", required=True)
    ap.add_argument("--warmup", type=float, default=30.0, help="seconds before measuring")
    ap.add_argument("--window", type=float, default=60.0, help="seconds measured")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as state:
        cmd = [sys.executable, "-m", "daemon", "run", "--config", args.config,
               "--state-dir", state]
        env = {k: v for k, v in os.environ.items() if k != "NOTIFY_SOCKET"}
        proc = subprocess.Popen(cmd, cwd=REPO, env=env, stderr=subprocess.PIPE, text=True)
        try:
            time.sleep(args.warmup)
            if proc.poll() is not None:
                print(proc.stderr.read() if proc.stderr else "", file=sys.stderr)
                return 1
            pids = [proc.pid, *children(proc.pid)]
            before = {p: cpu_seconds(p) for p in pids}
            t0 = time.monotonic()
            time.sleep(args.window)
            wall = time.monotonic() - t0
            after = {p: cpu_seconds(p) for p in pids}
            names = {p: "daemon" if p == proc.pid else name_of(p) for p in pids}
        finally:
            proc.terminate()
            _, err = proc.communicate(timeout=60)
    total = 0.0
    for p in pids:
        share = (after[p] - before[p]) / wall
        total += share
        print(f"{names[p]:<18} pid {p:<7} {share:.2f} of a core")
    print(f"{'total':<18} {'':<11} {total:.2f} of a core over {wall:.0f} s")
    lines = [ln for ln in err.splitlines() if "stopped after" in ln or "model" in ln]
    for ln in lines[-3:]:
        print("log:", ln)
    return 0


if __name__ == "__main__":
    sys.exit(main())
