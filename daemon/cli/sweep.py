"""`vegbot sweep`: the buffer-size and stride sweeps of the paper's Figs 9 and 10 on one clip
(daemon/evaluate/sweep.py runs and scores them)."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

DESCRIPTION = """\
The buffer-size and stride sweeps of the paper's Figs 9 and 10, on one simulated clip.

For each buffer size iota ([learn] buffer_frames) and each stride xi ([learn] step_every_frames)
it writes a copy of the clip's scene.toml with that one key set (every other key as it was; the
camera sources made absolute, since the copy lives elsewhere), runs

  vegbot replay --config OUT/buffer_25/scene.toml --events OUT/buffer_25/events.jsonl --quiet

then draws one overlaid learning-curve PNG per sweep (OUT/buffer.png, OUT/stride.png), prints
Table II per value (objects entering from --after-minute on, against the worker) and writes the
same numbers to OUT/sweep.json.

  vegbot sweep --clip DIR --out SWEEPDIR \\
      [--buffers 25,50,100,200,400] [--strides 1,2,5,10,20] [--after-minute 10] [--jobs 1]

An empty list (--strides '') skips that sweep. --reuse keeps the events of a run whose config is
unchanged; --vegbot names the command to run (default: this Python's, python -m daemon).
Exits 1 when any replay failed (the others are still scored and drawn)."""


def int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a list like 25,50,100") from None
    if any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: every value must be at least 1")
    return values


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="buffer-size and stride sweeps (Figs 9, 10): replays, curves, Table II",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--clip", required=True, type=Path, help="folder with scene.toml, truth.json")
    p.add_argument("--out", required=True, type=Path, help="folder for configs, events, plots")
    p.add_argument(
        "--buffers",
        type=int_list,
        default=[25, 50, 100, 200, 400],
        help="buffer sizes to try (25,50,100,200,400)",
    )
    p.add_argument(
        "--strides", type=int_list, default=[1, 2, 5, 10, 20], help="strides to try (1,2,5,10,20)"
    )
    p.add_argument("--after-minute", type=float, default=10.0, help="Table II window start (10)")
    p.add_argument("--until-minute", type=float, help="Table II window end (the footage's)")
    p.add_argument("--threshold", type=float, default=0.5, help="removed when p_remove >= this")
    p.add_argument("--window", type=float, default=60.0, help="curve window, seconds (60)")
    p.add_argument("--jobs", type=int, default=1, help="replays at once (1)")
    p.add_argument("--reuse", action="store_true", help="keep events of unchanged runs")
    p.add_argument("--vegbot", help="command that runs vegbot (default: python -m daemon)")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    from daemon.errors import DataError
    from daemon.evaluate.curves import write_curve
    from daemon.evaluate.sweep import SWEEPS, plan, read_scene, run_all, score_runs, summary, table

    scene = read_scene(args.clip)
    truth = args.clip / "truth.json"
    if not truth.exists():
        raise DataError(f"{truth}: no ground truth in the clip folder")
    runs = plan(args.out, {"buffer": args.buffers, "stride": args.strides})
    print(f"{len(runs)} replays of {args.clip} into {args.out}, {args.jobs} at a time")
    # The same interpreter, so the replays run the vegbot that runs this sweep.
    vegbot = shlex.split(args.vegbot) if args.vegbot else [sys.executable, "-m", "daemon"]
    run_all(runs, scene, args.clip, vegbot, jobs=args.jobs, reuse=args.reuse,
            say=lambda line: print(line, flush=True))
    score_runs(runs, truth)
    window = (args.after_minute, args.until_minute, args.threshold)
    for sweep in SWEEPS.values():
        mine = [r for r in runs if r.sweep is sweep]
        if not mine:
            continue
        print("\n".join(table(mine, *window)))
        done = {f"{sweep.symbol} = {r.value}": r.records for r in mine if r.records is not None}
        if done:
            png = write_curve(
                done,
                args.out / f"{sweep.name}.png",
                sweep.title,
                window_s=args.window,
                threshold=args.threshold,
                mark_minute=args.after_minute,
            )
            print(f"  curves: {png}")
    (args.out / "sweep.json").write_text(json.dumps(summary(runs, *window), indent=2) + "\n")
    failed = [r for r in runs if r.records is None]
    if failed:
        print(f"{len(failed)} of {len(runs)} runs failed", file=sys.stderr)
    return 1 if failed else 0
