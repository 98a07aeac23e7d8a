"""`vegbot curves`: learning curves (the paper's Figs 9-11) from replay events, several runs
overlaid, with each run's Table II numbers (daemon/evaluate/curves.py draws them)."""

from __future__ import annotations

import argparse
from pathlib import Path

from daemon.errors import ConfigError

DESCRIPTION = """\
Learning curves (the paper's Figs 9-11) from replay events: moving error of the predictions
against the worker over belt time, and the removed class's moving recall; several runs overlaid.

  vegbot curves --truth DIR/truth.json --events ev.jsonl --out curve.png
  vegbot curves --truth DIR/truth.json \\
      --events a.jsonl --label "buffer 50" --events b.jsonl --label "buffer 100" --out sweep.png

Prints each run's Table II numbers (objects entering from --after-minute on) beside the plot."""


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    from daemon.evaluate.score import DEFAULT_THRESHOLD

    p = sub.add_parser(
        "curves",
        help="learning curves of one or more replays, overlaid (PNG), with Table II",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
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
        choices=("removed", "target"),  # curves.AGAINST, not imported: it pulls in matplotlib
        default="removed",
        help="score against the worker's action (removed) or the task (target)",
    )
    p.add_argument("--accuracy", action="store_true", help="plot accuracy instead of error")
    p.add_argument(
        "--threshold", type=float, default=DEFAULT_THRESHOLD, help="removed when p_remove >= this"
    )
    p.add_argument(
        "--after-minute",
        type=float,
        default=10.0,
        help="Table II window start, also marked on the plot (10)",
    )
    p.set_defaults(func=cmd_curves)


def cmd_curves(args: argparse.Namespace) -> int:
    from daemon.evaluate.curves import write_curve
    from daemon.evaluate.score import ObjectRecord, object_records, score_selection
    from daemon.evaluate.truth import load_truth
    from daemon.events import read_events

    if len(args.label) > len(args.events):
        raise ConfigError(f"--label: {len(args.label)} names for {len(args.events)} --events")
    if args.window <= 0 or (args.window_objects is not None and args.window_objects < 1):
        raise ConfigError("--window, --window-objects: the moving window must be positive")
    truth = load_truth(args.truth)
    runs: dict[str, list[ObjectRecord]] = {}
    for n, ev in enumerate(args.events):
        name = args.label[n] if n < len(args.label) else Path(ev).stem
        runs[name] = object_records(truth, read_events(ev))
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
