#!/usr/bin/env python3
"""Replay and score every clip of a set that tools/make_heldout.py rendered, as one table, the
held-out clips apart from the others (never tune on them; see daemon/sim/style.py).

    .venv/bin/python tools/make_heldout.py --out /tmp/sets --seconds 45
    nice -n 10 .venv/bin/python tools/score_set.py /tmp/sets [--only NAME ...] [--json OUT]

Learning is off: the figures are the observer's (detection centre in view and strict, one track
per object, labels, and the worst minute of labels), which the learner does not change."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from daemon.config import load_config
from daemon.evaluate.score import label_minutes, score
from daemon.evaluate.truth import load_truth
from daemon.events import read_events
from daemon.runtime.replay import run_replay

COLUMNS = ("in view A", "in view P", "strict A", "strict P", "one track", "labels", "worst min")


def score_clip(folder: Path) -> dict[str, Any]:
    cfg = load_config(folder / "scene.toml")
    cfg = replace(cfg, learn=replace(cfg.learn, enabled=False))
    with tempfile.TemporaryDirectory(prefix="vegbot-score-set-") as tmp:
        events_path = Path(tmp) / "events.jsonl"
        started = time.perf_counter()
        run_replay(cfg, events_path, progress=False)
        took = time.perf_counter() - started
        truth, events = load_truth(folder / "truth.json"), read_events(events_path)
    result = score(truth, events, after_minute=0.0)
    minutes = [m.accuracy for m in label_minutes(truth, events) if m.judged]
    view = result.detection_in_view or {}
    return {
        "in view A": view["anterior"].accuracy if "anterior" in view else None,
        "in view P": view["posterior"].accuracy if "posterior" in view else None,
        "strict A": result.detection["anterior"].accuracy,
        "strict P": result.detection["posterior"].accuracy,
        "one track": result.one_track.figure,
        "labels": result.labels.accuracy,
        "worst min": min(minutes) if minutes else None,
        "objects": result.one_track.objects,
        "replay_s": took,
    }


def _row(name: str, r: dict[str, Any]) -> str:
    cells = [("-" if r[c] is None else f"{100 * r[c]:.2f}") for c in COLUMNS]
    return f"{name:36s} " + " ".join(f"{c:>9s}" for c in cells) + f" {r['objects']:>7d}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path, help="the --out folder of tools/make_heldout.py")
    ap.add_argument("--only", nargs="*", default=None, metavar="NAME", help="just these clips")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args(argv)
    try:
        index = json.loads((args.root / "index.json").read_text())
    except (OSError, ValueError) as e:
        print(f"score_set: {args.root / 'index.json'}: {e}", file=sys.stderr)
        return 66
    results: dict[str, dict[str, Any]] = {}
    header = f"{'clip':36s} " + " ".join(f"{c:>9s}" for c in COLUMNS) + f" {'objects':>7s}"
    for held in (False, True):
        clips = [c for c in index if c["held_out"] == held
                 and (args.only is None or c["name"] in args.only)]
        if not clips:
            continue
        print("HELD-OUT (never tuned on)" if held else "tuned on / geometry", flush=True)
        print(header)
        for c in clips:
            key = f"{c['set']}/{c['name']}"
            results[key] = {**score_clip(Path(c["folder"])), "held_out": held}
            print(_row(key, results[key]), flush=True)
        print()
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
