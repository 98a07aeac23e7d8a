"""`vegbot errors`: Table I's misses and false detections of a replay, sorted into kinds."""

from __future__ import annotations

import argparse

from daemon.errors import ConfigError
from daemon.evaluate import error_kinds


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "errors",
        help="sort a replay's Table I errors into kinds (merged, split, unseen, ghost, ...)",
        description=f"{error_kinds.__doc__}\n\nThe objects with the most missed frames are "
        "listed last, with a frame to look at.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--truth", required=True, help="truth.json (the simulator's, or anyone's)")
    p.add_argument("--events", required=True, help="events.jsonl from vegbot replay")
    p.add_argument("--size", default="640x480", help="image size WxH, for 'at the edge'")
    p.add_argument("--worst", type=int, default=10, help="how many objects to list")
    p.set_defaults(func=cmd_errors)


def cmd_errors(args: argparse.Namespace) -> int:
    from daemon.evaluate.truth import load_truth
    from daemon.events import read_events

    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--size {args.size!r}: expected WxH, e.g. 640x480") from None
    truth = load_truth(args.truth)
    extras = error_kinds.truth_extras(args.truth)
    report = error_kinds.classify(truth, extras, read_events(args.events), (w, h))
    print("\n".join(error_kinds.report_lines(report, extras, args.worst)))
    return 0
