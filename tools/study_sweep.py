#!/usr/bin/env python3
"""Several learner settings on one or more recordings (`vegbot replay --dump-labels`), side by
side: Table II against the task, ECE of p_remove, and what each costs. Runs a process per
setting (at most --jobs at once), each single-threaded like the learner.

    .venv/bin/python tools/study_sweep.py --clip DIR:rec.npz:ev.jsonl [--clip ...] \\
        --variant "" --variant "lr=1e-3 calibrate=false" --after-minute 2.5 \\
        [--json out.json] [--plot frontier.png]

A clip is the simulator's folder (its truth.json), the recording and that replay's events.
Each variant is a space-separated list of KEY=VALUE [learn] settings over the recorded ones;
"" is the recorded settings. Numbers are pooled over the clips (counts added up)."""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _one(clip: tuple[str, str, str], variant: str, after_minute: float) -> dict[str, Any]:
    from daemon.evaluate import calibration
    from daemon.evaluate.score import object_records, score_selection
    from daemon.evaluate.truth import load_truth
    from daemon.events import read_events
    from daemon.learn.recording import load_recording
    from daemon.learn.study import learn_config, run_study, with_predictions

    folder, rec_path, events_path = clip
    rec = load_recording(rec_path)
    cfg = learn_config(rec.meta["learn"], variant.split())
    result = run_study(rec, cfg)
    merged = with_predictions(read_events(events_path), result.predictions)
    records = object_records(load_truth(Path(folder) / "truth.json"), merged)
    sel = score_selection(records, after_minute, None, cfg.threshold)
    rel = calibration.of_records(records, after_minute, "task")
    ticks = rec.t[rec.ops[:, 0] == 0]
    return {
        "variant": variant or "defaults", "clip": folder,
        "task": sel.task.as_dict(), "worker": sel.worker.as_dict(),
        "ece_sum": rel.ece * rel.objects, "ece_n": rel.objects,
        "floor_sum": rel.floor * rel.objects,
        "train_s": result.train_s, "steps": result.steps, "belt_s": float(ticks[-1] - ticks[0]),
        "infer_s": result.infer_s, "predictions": len(result.predictions),
    }


def _pool(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def add(key: str, against: str) -> int:
        return sum(int(r[against][key]) for r in rows)

    t = {k: add(k, "task") for k in ("judged", "correct", "true_removed", "predicted_removed",
                                     "actually_removed")}
    return {
        "variant": rows[0]["variant"],
        "accuracy": t["correct"] / max(1, t["judged"]),
        "recall": t["true_removed"] / max(1, t["actually_removed"]),
        "precision": t["true_removed"] / max(1, t["predicted_removed"]),
        "judged": t["judged"], "removed": t["actually_removed"],
        "ece": sum(r["ece_sum"] for r in rows) / max(1, sum(r["ece_n"] for r in rows)),
        # what a calibrated p would show on the same objects (daemon/evaluate/calibration.py)
        "ece_floor": sum(r["floor_sum"] for r in rows) / max(1, sum(r["ece_n"] for r in rows)),
        "ms_step": 1000 * sum(r["train_s"] for r in rows) / max(1, sum(r["steps"] for r in rows)),
        "cpu_per_belt_s": sum(r["train_s"] for r in rows) / sum(r["belt_s"] for r in rows),
        "ms_object": 1000 * sum(r["infer_s"] for r in rows)
        / max(1, sum(r["predictions"] for r in rows)),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--clip", action="append", default=[], metavar="DIR:REC:EVENTS")
    p.add_argument("--variant", action="append", default=[])
    p.add_argument("--rows", action="append", default=[], metavar="JSON",
                   help="pooled rows of an earlier --json, shown and plotted first")
    p.add_argument("--after-minute", type=float, default=10.0)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--json", help="write the pooled rows here")
    p.add_argument("--plot", help="accuracy against training cost, PNG")
    args = p.parse_args(argv)
    clips = [tuple(c.split(":")) for c in args.clip]
    if any(len(c) != 3 for c in clips):
        p.error("--clip takes DIR:REC:EVENTS")
    if args.variant and not clips:
        p.error("--variant needs at least one --clip")
    pooled: list[dict[str, Any]] = []
    for path in args.rows:
        pooled += json.loads(Path(path).read_text())
    with ProcessPoolExecutor(args.jobs) as ex:
        futures = {(v, c): ex.submit(_one, c, v, args.after_minute)  # type: ignore[arg-type]
                   for v in args.variant for c in clips}
        rows = {k: f.result() for k, f in futures.items()}
    pooled += [_pool([rows[(v, c)] for c in clips]) for v in args.variant]  # type: ignore[index]
    if not pooled:
        p.error("nothing to show: give --clip and --variant, or --rows")
    print(f"{'variant':<48} {'judged':>6} {'acc':>7} {'recall':>7} {'prec':>7} {'ECE':>6} "
          f"{'floor':>6} {'ms/step':>8} {'CPU/s':>6} {'ms/obj':>7}")
    for r in pooled:
        print(f"{r['variant']:<48} {r['judged']:>6} {100 * r['accuracy']:>6.2f}% "
              f"{100 * r['recall']:>6.1f}% {100 * r['precision']:>6.1f}% {r['ece']:>6.3f} "
              f"{r.get('ece_floor', float('nan')):>6.3f} "
              f"{r['ms_step']:>8.1f} {r['cpu_per_belt_s']:>6.3f} {r['ms_object']:>7.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(pooled, indent=1))
    if args.plot:
        _plot(pooled, args.plot)
    return 0


def _plot(rows: list[dict[str, Any]], out: str) -> None:
    """The frontier: accuracy against the trainer's CPU per belt-second (left) and against
    ONNX Runtime's time per object (right), one labelled point per variant."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 4.0 + 0.18 * len(rows)), dpi=100)
    FigureCanvasAgg(fig)
    panels = (("cpu_per_belt_s", "trainer CPU-seconds per belt-second"),
              ("ms_object", "inference ms per object (ONNX Runtime)"))
    for i, (key, label) in enumerate(panels):
        ax = fig.add_subplot(1, 2, i + 1)
        for n, r in enumerate(rows, 1):
            ax.scatter(r[key], 100 * r["accuracy"], s=25,
                       label=f"{n}: {r['variant']} (recall {100 * r['recall']:.0f} %)")
            ax.annotate(str(n), (r[key], 100 * r["accuracy"]), fontsize=8,
                        xytext=(3, 3), textcoords="offset points")
        ax.set_xlabel(label)
        ax.set_ylabel("accuracy against the task, %")
        ax.grid(alpha=0.3)
    # Variant names are long and the points crowd: numbers on the points, names below.
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", fontsize=7, ncol=2, frameon=False)
    fig.suptitle("accuracy against cost")
    fig.tight_layout(rect=(0.0, 0.09 * (1 + len(rows) / 2) / 2, 1.0, 1.0))
    fig.savefig(out)


if __name__ == "__main__":
    raise SystemExit(main())
