"""`vegbot study`: re-run the learner on a replay's recorded labels with other settings."""

from __future__ import annotations

import argparse
import json
from typing import Any

from daemon.errors import ConfigError

DESCRIPTION = """\
Judge a learner setting in the time the learner alone takes, not a replay. First record what the
learner gets during one replay:

  vegbot replay --config DIR/scene.toml --events ev.jsonl --dump-labels rec.npz

then re-run the learner on it, through the same step/export/hand-off schedule, with any [learn]
settings (TOML values) over the recorded ones:

  vegbot study --labels rec.npz --events ev.jsonl --truth DIR/truth.json --set lr=1e-3

With no --set the predictions are the replay's own. Prints Table II (against the worker and,
with --truth, against the task) for objects entering from --after-minute on, the expected
calibration error of p_remove, and the learner's cost."""


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "study",
        help="re-run the learner on a replay's recorded labels with other settings",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--labels", required=True, help="recording from `vegbot replay --dump-labels`")
    p.add_argument("--events", required=True, help="that replay's events.jsonl")
    p.add_argument("--truth", help="truth.json, to score against the task as well")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a [learn] setting over the recorded ones (repeatable)")
    p.add_argument("--after-minute", type=float, default=10.0, metavar="M",
                   help="score objects entering from minute M on (default 10)")
    p.add_argument("--out-events", help="write the events with the study's predictions here")
    p.add_argument("--reliability", metavar="PNG", help="write the reliability diagram here")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=cmd_study)


def cmd_study(args: argparse.Namespace) -> int:
    from daemon.evaluate import calibration
    from daemon.evaluate.score import AgreementScore, object_records, score_selection
    from daemon.evaluate.truth import load_truth
    from daemon.events import EventWriter, read_events
    from daemon.learn.recording import load_recording
    from daemon.learn.study import describe, learn_config, run_study, with_predictions

    if args.after_minute < 0:
        raise ConfigError(f"--after-minute must be 0 or more, not {args.after_minute:g}")
    rec = load_recording(args.labels)
    cfg = learn_config(rec.meta["learn"], args.set)
    events = read_events(args.events)
    result = run_study(rec, cfg)
    merged = with_predictions(events, result.predictions)
    if args.out_events:
        writer = EventWriter(args.out_events)
        writer.write_all(merged)
        writer.close()
    out: dict[str, Any] = {
        "settings": describe(cfg, rec.meta["learn"]),
        "steps": result.steps,
        "models": result.exports,
        "seconds": round(result.seconds, 2),
        "train_ms_per_step": round(1000 * result.train_s / max(1, result.steps), 2),
        "infer_ms_per_object": round(1000 * result.infer_s / max(1, len(result.predictions)), 3),
        "train_cpu_per_belt_s": round(result.train_s / _belt_seconds(rec), 4),
    }
    scores: dict[str, AgreementScore] = {}
    curves: dict[str, calibration.Reliability] = {}
    if args.truth:
        records = object_records(load_truth(args.truth), merged)
        sel = score_selection(records, args.after_minute, None, cfg.threshold)
        scores = {"worker": sel.worker, "task": sel.task}
        out["unpredicted"] = sel.unpredicted
        for against in ("task", "worker"):
            curves[against] = calibration.of_records(records, args.after_minute, against)
    else:
        scores = {"labels": _against_labels(merged, 60.0 * args.after_minute, cfg.threshold)}
    out["score"] = {k: v.as_dict() for k, v in scores.items()}
    out["ece"] = {k: round(c.ece, 4) for k, c in curves.items()}
    out["ece_floor"] = {k: round(c.floor, 4) for k, c in curves.items()}
    if args.reliability and curves:
        calibration.write_reliability(curves, args.reliability, out["settings"])
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"study: {out['settings']}: {result.steps} steps, {result.exports} models, "
          f"{result.seconds:.1f} s; {out['train_ms_per_step']} ms a step "
          f"({out['train_cpu_per_belt_s']} CPU-s per belt-second), "
          f"{out['infer_ms_per_object']} ms inference per object")
    unpredicted = f", {out['unpredicted']} unpredicted (counted wrong)" if args.truth else ""
    print(f"  objects entering from minute {args.after_minute:g}{unpredicted}")
    print(f"  {'against':<10} {'judged':>7} {'removed':>8} {'accuracy':>9} {'recall':>8} "
          f"{'precision':>10}")
    for name, a in scores.items():
        print(f"  {name:<10} {a.judged:>7} {a.actually_removed:>8} {100 * a.accuracy:>8.2f}%"
              f" {100 * a.recall:>7.2f}% {100 * a.precision:>9.2f}%")
    for name, c in curves.items():
        print("\n".join(calibration.lines(c, f"p_remove against the {name}")))
    return 0


def _belt_seconds(rec: Any) -> float:
    ticks = rec.t[rec.ops[:, 0] == 0]
    return float(ticks[-1] - ticks[0]) if len(ticks) > 1 else 1.0


def _against_labels(events: list[dict[str, Any]], after_s: float, threshold: float) -> Any:
    """Prequential, against the observer's labels (no truth): the replay summary's figure."""
    from daemon.evaluate.prequential import judge_recorded

    timed = sorted(events, key=lambda e: (float(e.get("t", 0.0)), e.get("type") != "prediction"))
    return judge_recorded(timed, after_s, threshold).score

