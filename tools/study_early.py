#!/usr/bin/env python3
"""How fast a learner setting learns: one study run (`vegbot study`'s schedule on a recording of
`vegbot replay --dump-labels`), scored against the task in half-minute windows of belt time and
from each minute on, so early learning (what the trust gate waits for) can be compared.

    .venv/bin/python tools/study_early.py --clip DIR:rec.npz:ev.jsonl [--set KEY=VALUE ...]

DIR is the simulator's folder (its truth.json). Each --set is a [learn] setting over the
recorded ones, as `vegbot study --set`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

STARTS = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 6.0, 8.0, 10.0, 12.0)


def _row(sel: Any) -> str:
    t = sel.task
    if not t.judged:
        return "n   0"
    return (f"n {t.judged:3} acc {100 * t.correct / t.judged:6.2f} % recall "
            f"{100 * t.true_removed / max(1, t.actually_removed):5.1f} % precision "
            f"{100 * t.true_removed / max(1, t.predicted_removed):5.1f} %")


def main(argv: list[str] | None = None) -> int:
    from daemon.evaluate import calibration
    from daemon.evaluate.score import object_records, score_selection
    from daemon.evaluate.truth import load_truth
    from daemon.events import read_events
    from daemon.learn.recording import load_recording
    from daemon.learn.study import describe, learn_config, run_study, with_predictions

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--clip", required=True, metavar="DIR:REC:EVENTS")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args(argv)
    parts = args.clip.split(":")
    if len(parts) != 3:
        p.error("--clip takes DIR:REC:EVENTS")
    folder, rec_path, events_path = parts
    rec = load_recording(rec_path)
    cfg = learn_config(rec.meta["learn"], args.set)
    result = run_study(rec, cfg)
    merged = with_predictions(read_events(events_path), result.predictions)
    records = object_records(load_truth(Path(folder) / "truth.json"), merged)
    print(f"{describe(cfg, rec.meta['learn'])}: {result.steps} steps")
    for i, lo in enumerate(STARTS):
        hi = STARTS[i + 1] if i + 1 < len(STARTS) else None
        after = score_selection(records, lo, None, cfg.threshold)
        if not after.task.judged:
            break
        ece = calibration.of_records(records, lo, "task").ece
        print(f"[{lo:4.1f}, {'end' if hi is None else f'{hi:4.1f}'}) "
              f"{_row(score_selection(records, lo, hi, cfg.threshold))}   |   from {lo:4.1f}: "
              f"{_row(after)} ECE {ece:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
