"""Bytes the learner and the daemon write to storage, per day of belt: `vegbot replay` (learner
on) over a clip, its state directory on a real disk, and this process's own write_bytes from
/proc/self/io read after the replay has exited (the kernel adds reaped children's I/O to the
parent's: the replay, its learner process and anything they started).

    .venv/bin/python tools/write_volume.py --config CLIP/scene.toml --repeat 5

Prints belt seconds replayed, bytes written, and that extrapolated to a day of belt; and the
state directory's files at the end. The events file goes to /dev/null. --pythonpath runs
another checkout's code (e.g. an older commit, for a before/after comparison).

Replay runs the learner's schedule on belt time (checkpoints, exports) exactly as live does,
so bytes per belt second carry over to `vegbot run`; the audit log is live only and is measured
by tools/soak.py."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))  # for soak.repeated when run from a checkout

from soak import repeated  # noqa: E402


def write_bytes() -> int:
    for line in Path("/proc/self/io").read_text().splitlines():
        if line.startswith("write_bytes:"):
            return int(line.split()[1])
    raise RuntimeError("no write_bytes in /proc/self/io")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--config", required=True)
    ap.add_argument("--repeat", type=int, default=1, help="play the clip this many times")
    ap.add_argument("--pythonpath", help="run the daemon from this checkout instead")
    ap.add_argument("--workdir", help="where the footage and state go (default: a temp dir "
                                      "under /var/tmp, a real disk)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(dir=args.workdir or "/var/tmp") as tmp:
        config = Path(args.config)
        if args.repeat > 1:
            config = repeated(config, args.repeat, Path(tmp) / "footage")
        frames = _frames(config)
        state = Path(tmp) / "state"
        env = dict(os.environ)
        if args.pythonpath:
            env["PYTHONPATH"] = args.pythonpath
        os.sync()
        before = write_bytes()
        t0 = time.monotonic()
        subprocess.run([sys.executable, "-m", "daemon", "replay", "--config", str(config),
                        "--events", "/dev/null", "--quiet", "--state-dir", str(state)],
                       check=True, env=env, cwd=args.pythonpath or REPO)
        os.sync()  # writeback of what the replay dirtied is charged to it
        written = write_bytes() - before
        belt_s = frames / _fps(config)
        files = {str(p.relative_to(state)): p.stat().st_size
                 for p in sorted(state.rglob("*")) if p.is_file()}
        print(json.dumps({
            "belt_s": round(belt_s, 1), "wall_s": round(time.monotonic() - t0, 1),
            "bytes_written": written, "mb_per_belt_day": round(written * 86400 / belt_s / 1e6, 1),
            "state_files": files,
        }, indent=1))
    return 0


def _fps(config: Path) -> float:
    import tomllib

    return float(tomllib.loads(config.read_text())["cameras"].get("fps", 30.0))


def _frames(config: Path) -> int:
    import tomllib

    import cv2

    scene = tomllib.loads(config.read_text())
    src = Path(scene["cameras"]["anterior"]["source"])
    src = src if src.is_absolute() else config.parent / src
    cap = cv2.VideoCapture(str(src))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    return n


if __name__ == "__main__":
    sys.exit(main())
