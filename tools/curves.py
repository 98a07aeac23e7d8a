#!/usr/bin/env python3
"""Learning curves (the paper's Figs 9-11) from replay events: moving error of the predictions
against the worker over belt time, and the removed class's moving recall; several runs overlaid.

    .venv/bin/python tools/curves.py --truth DIR/truth.json --events ev.jsonl --out curve.png
    .venv/bin/python tools/curves.py --truth DIR/truth.json \\
        --events a.jsonl --label "buffer 50" --events b.jsonl --label "buffer 100" --out sweep.png

Prints each run's Table II numbers (objects entering from --after-minute on) beside the plot."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from daemon.errors import VegbotError  # noqa: E402
from daemon.evaluate.curves import AGAINST, write_curve  # noqa: E402
from daemon.evaluate.score import ObjectRecord, object_records, score_selection  # noqa: E402
from daemon.evaluate.truth import load_truth  # noqa: E402
from daemon.events import read_events  # noqa: E402


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--truth", required=True, help="truth.json from the simulator")
    p.add_argument(
        "--events", action="append", required=True, help="events.jsonl of one run (repeatable)"
    )
    p.add_argument(
        "--label", action="append", default=[], help="legend name of each --events, in order"
    )
    p.add_argument("--out", required=True, help="PNG to write")
    p.add_argument("--title", default="", help="figure title")
    p.add_argument(
        "--window", type=float, default=60.0, help="moving window, seconds of belt time (60)"
    )
    p.add_argument("--window-objects", type=int, help="moving window of this many objects instead")
    p.add_argument(
        "--against",
        choices=AGAINST,
        default="removed",
        help="score against the worker's action (removed) or the task (target)",
    )
    p.add_argument("--accuracy", action="store_true", help="plot accuracy instead of error")
    p.add_argument("--threshold", type=float, default=0.5, help="removed when p_remove >= this")
    p.add_argument(
        "--after-minute",
        type=float,
        default=10.0,
        help="Table II window start, also marked on the plot (10)",
    )
    args = p.parse_args(argv)
    if len(args.label) > len(args.events):
        p.error("more --label than --events")
    if args.window <= 0 or (args.window_objects is not None and args.window_objects < 1):
        p.error("the moving window must be positive")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        truth = load_truth(args.truth)
        runs: dict[str, list[ObjectRecord]] = {}
        for n, ev in enumerate(args.events):
            name = args.label[n] if n < len(args.label) else Path(ev).stem
            runs[name] = object_records(truth, read_events(ev))
    except VegbotError as e:
        print(f"curves: {e}", file=sys.stderr)
        return e.exit_code
    out = write_curve(
        runs,
        args.out,
        args.title,
        window_s=args.window,
        window_objects=args.window_objects,
        threshold=args.threshold,
        against=args.against,
        metric="accuracy" if args.accuracy else "error",
        mark_minute=args.after_minute,
    )
    print(f"from minute {args.after_minute:g}, against {args.against}:")
    print(f"  {'run':<20} {'objects':>8} {'accuracy':>9} {'recall':>8} {'precision':>10}")
    for name, records in runs.items():
        sel = score_selection(records, args.after_minute, None, args.threshold)
        a = sel.worker if args.against == "removed" else sel.task
        print(
            f"  {name:<20} {sel.judged:>8} {100 * a.accuracy:>8.2f}% {100 * a.recall:>7.2f}%"
            f" {100 * a.precision:>9.2f}%"
        )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
