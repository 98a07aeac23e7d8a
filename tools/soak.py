"""Soak: the live daemon (`vegbot run`) on recorded footage played at camera pace, with the
learner on, for as long as the footage lasts (or --minutes); every process's memory and writes
sampled from /proc, the audit log checked against the labels at the end.

    vegbot simulate --out CLIP --minutes 2 --seed 21
    nice -n 10 .venv/bin/python tools/soak.py --config CLIP/scene.toml --repeat 16 \\
        --minutes 30 --out /tmp/soak.json

--repeat N plays the clip N times over (written once, end to end, beside a copy of the scene
config in a temporary folder), since rendering 30 minutes of belt takes longer than the soak.

Prints one line per sample (minute, RSS per process, MB written under the state directory)
and, at the end: RSS at minute 5 and at the end per process with the growth between them,
bytes written per process (/proc/PID/io write_bytes: what reached the block layer, the
page-cache writeback included) and per day at that rate, the state directory's size, and audit
rows against label events (they must be equal: every object labelled is recorded). Exits 1 if
they differ or a process grew by more than --max-growth between minute 5 and the end."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
    return out


def role(pid: int, main: int) -> str:
    if pid == main:
        return "main"
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return "gone"
    if "resource_tracker" in cmd:
        return "resource-tracker"
    if "firmware_io.ioproc" in cmd:
        return "io"
    return "learner" if "multiprocessing" in cmd else cmd[:40]


def rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def write_bytes(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/io").read_text().splitlines():
            if line.startswith("write_bytes:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def tree_size(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--config", required=True, help="scene config whose sources are files")
    ap.add_argument("--minutes", type=float, default=30.0, help="stop after this long")
    ap.add_argument("--sample-s", type=float, default=15.0)
    ap.add_argument("--state-dir", help="default: a temporary directory")
    ap.add_argument("--out", help="write every sample and the summary here (JSON)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="play the clip this many times end to end (default 1)")
    ap.add_argument("--max-growth", type=float, default=0.05,
                    help="allowed RSS growth per process, minute 5 to the end (default 0.05)")
    args = ap.parse_args()
    # The events file and the daemon's log go to a tmpfs, so that write_bytes counts only what
    # the appliance itself writes (its state directory) — the unit writes no events file.
    shm = "/dev/shm" if Path("/dev/shm").is_dir() else None
    with tempfile.TemporaryDirectory() as tmp, tempfile.TemporaryDirectory(dir=shm) as scratch:
        state = Path(args.state_dir or Path(tmp) / "state")
        if args.repeat > 1:
            args.config = str(repeated(Path(args.config), args.repeat, Path(tmp) / "footage"))
        return soak(args, state, Path(scratch))


def repeated(config: Path, times: int, folder: Path) -> Path:
    """A copy of the scene whose two videos are the originals `times` times over."""
    import tomllib

    import cv2

    folder.mkdir(parents=True)
    scene = tomllib.loads(config.read_text())
    text = config.read_text()
    for name in ("anterior", "posterior"):
        src = Path(scene["cameras"][name]["source"])
        src = src if src.is_absolute() else config.parent / src
        dst = folder / f"{name}.mp4"
        cap = cv2.VideoCapture(str(src))
        fps = cap.get(cv2.CAP_PROP_FPS)
        size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        out = cv2.VideoWriter(str(dst), cv2.VideoWriter.fourcc(*"mp4v"), fps, size)
        for _ in range(times):
            cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            while True:
                ok, frame = cap.read()
                if not ok:
                    break
                out.write(frame)
        out.release()
        cap.release()
        text = text.replace(f'"{scene["cameras"][name]["source"]}"', f'"{dst}"')
    (folder / "scene.toml").write_text(text)
    return folder / "scene.toml"


def soak(args: argparse.Namespace, state: Path, scratch: Path) -> int:
    events = scratch / "events.jsonl"
    cmd = [sys.executable, "-m", "daemon", "run", "--config", args.config,
           "--state-dir", str(state), "--events", str(events)]
    env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC")}
    log = open(scratch / "daemon.log", "w")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stderr=log, text=True)
    t0 = time.monotonic()
    samples: list[dict[str, object]] = []
    roles: dict[int, str] = {}
    last_written: dict[str, int] = {}  # role -> write_bytes of its (latest) process
    written_done: dict[str, int] = {}  # role -> bytes of processes of that role that ended
    try:
        while proc.poll() is None and time.monotonic() - t0 < 60 * args.minutes:
            time.sleep(args.sample_s)
            minute = (time.monotonic() - t0) / 60
            sample: dict[str, object] = {"minute": round(minute, 2)}
            seen: dict[str, int] = {}
            for pid in [proc.pid, *children(proc.pid)]:
                name = roles.setdefault(pid, role(pid, proc.pid))
                rss, wb = rss_kb(pid), write_bytes(pid)
                if rss is None or wb is None:
                    continue
                sample[f"{name}_rss_mb"] = round(rss / 1024, 1)
                seen[name] = wb
            for name, wb in seen.items():
                if wb < last_written.get(name, 0):  # a new process of that role (a restart)
                    written_done[name] = written_done.get(name, 0) + last_written[name]
                last_written[name] = wb
                sample[f"{name}_written_mb"] = round((wb + written_done.get(name, 0)) / 1e6, 2)
            sample["state_mb"] = round(tree_size(state) / 1e6, 2)
            samples.append(sample)
            print(json.dumps(sample), flush=True)
    finally:
        elapsed = time.monotonic() - t0
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()
        tail = (scratch / "daemon.log").read_text().splitlines()[-5:]
        print("daemon log, last lines:", *tail, sep="\n  ")
    return report(args, samples, elapsed, state, events, proc.returncode)


def report(args: argparse.Namespace, samples: list[dict[str, object]], elapsed: float,
           state: Path, events: Path, rc: int) -> int:
    labels = 0
    if events.exists():
        labels = sum(1 for line in events.read_text().splitlines()
                     if json.loads(line)["type"] == "label")
    con = sqlite3.connect(state / "audit.db")
    rows = con.execute("SELECT count(*) FROM objects").fetchone()[0]
    con.close()
    at5 = next((s for s in samples if float(s["minute"]) >= 5), samples[0] if samples else {})
    end = samples[-1] if samples else {}
    summary: dict[str, object] = {"minutes": round(elapsed / 60, 1), "exit_code": rc,
                                  "labels": labels, "audit_rows": rows}
    ok = rc == 0 and labels == rows
    for key in sorted(k for k in end if k.endswith("_rss_mb")):
        a, b = float(at5.get(key, 0.0)), float(end[key])  # type: ignore[arg-type]
        growth = (b - a) / a if a else 0.0
        summary[key.replace("_rss_mb", "")] = {"rss_mb_minute_5": a, "rss_mb_end": b,
                                              "growth": round(growth, 4)}
        ok = ok and growth <= args.max_growth
    per_day = 86400 / elapsed
    for key in sorted(k for k in end if k.endswith("_written_mb")):
        mb = float(end[key])  # type: ignore[arg-type]
        summary[key] = {"total": mb, "per_day": round(mb * per_day, 1)}
    summary["state_dir_mb"] = end.get("state_mb")
    print(json.dumps(summary, indent=1))
    if args.out:
        Path(args.out).write_text(json.dumps({"samples": samples, "summary": summary}, indent=1))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
