"""How the trust gate's default bars and windows were chosen: the real TrustGate fed synthetic
object streams (Monte Carlo), printing objects to open, judged objects to close after a task
change, and how often a weak model opens.

    .venv/bin/python tools/gate_defaults.py [--runs 200] [--keep-window N] [--remove-window N]

Stream: one kind in seven is the target (the paper's remove-one-of-seven tasks); the worker misses
a target with probability e and takes a non-target with e/2 (daemon/sim/worker.py's model). While
the gate is open, would-remove objects are jetted except the audit fraction, and only worker-decided
objects are judged, as in daemon/jets/stage.py."""

from __future__ import annotations

import argparse
import logging
import random
import statistics
from collections import Counter
from dataclasses import replace

from daemon.config import JetsConfig
from daemon.jets.gate import TrustGate

SHARE = 1 / 7


def run(cfg: JetsConfig, rng: random.Random, e: float, recall: float, fpr: float,
        objects: int, change_at: int | None,
        why: Counter[str] | None = None) -> tuple[int | None, int | None, int]:
    """(objects until the gate opened, judged objects from the task change until it closed,
    times it closed before the change: a good model's gate flapping)."""
    gate = TrustGate(cfg)
    opened_at = None
    judged_since_change = 0
    for i in range(objects):
        changed = change_at is not None and i >= change_at
        # the model's idea of the task is the old one; after a change, another kind is wanted
        model_target = rng.random() < SHARE
        if changed:
            target = (not model_target) and rng.random() < SHARE / (1 - SHARE)
        else:
            target = model_target
        remove = rng.random() < (recall if model_target else fpr)
        worker = rng.random() >= e if target else rng.random() < e / 2
        gate.decided(remove)
        fire = gate.open and remove and rng.random() >= cfg.audit_fraction
        if not fire:
            gate.judge(remove, worker)
            if changed:
                judged_since_change += 1
        was = gate.open
        gate.update(float(i), None)
        if why is not None and was and not gate.open and not changed:
            why[gate.why or "?"] += 1
        if gate.open and opened_at is None:
            opened_at = i + 1
        if changed and was and not gate.open:
            return opened_at, judged_since_change, gate.closed - 1
    return opened_at, None, gate.closed


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--keep-window", type=int, default=JetsConfig.keep_window)
    ap.add_argument("--remove-window", type=int, default=JetsConfig.remove_window)
    ap.add_argument("--hysteresis", type=float, default=JetsConfig.hysteresis)
    ap.add_argument("--change-evidence", type=float, default=JetsConfig.change_evidence)
    a = ap.parse_args()
    logging.disable(logging.WARNING)
    cfg = replace(JetsConfig(), keep_window=a.keep_window, remove_window=a.remove_window,
                  hysteresis=a.hysteresis, change_evidence=a.change_evidence)
    print(f"bars: agreement {cfg.agreement_bar}, precision {cfg.precision_bar}, recall "
          f"{cfg.recall_bar}, hysteresis {cfg.hysteresis}; windows keep {cfg.keep_window}, "
          f"remove {cfg.remove_window}; change evidence {cfg.change_evidence} nats; "
          f"{a.runs} runs each")
    rng = random.Random(1)
    for e in (0.01, 0.02, 0.03):
        opens, closes, flaps = [], [], 0
        why: Counter[str] = Counter()
        for _ in range(a.runs):
            o, c, f = run(cfg, rng, e, 1.0, 0.0, 3000, 1500, why)
            opens.append(o)
            closes.append(c)
            flaps += f
        got = sorted(o for o in opens if o is not None)
        shut = sorted(c for c in closes if c is not None)
        print(f"task-perfect model, worker errs {100 * e:.0f} %: opened in "
              f"{len(got)}/{a.runs} runs, objects to open p50 {_q(got, .5)} p90 {_q(got, .9)}; "
              f"after a task change closed in {len(shut)}/{a.runs}, judged objects to close "
              f"p50 {_q(shut, .5)} p90 {_q(shut, .9)} max {max(shut, default=None)}; "
              f"{flaps} closes before the change"
              + (f" ({', '.join(f'{n} {w}' for w, n in why.most_common())})" if why else ""))
    for name, recall, fpr in (("recall 90 %, 1 % false removes", 0.90, 0.01),
                              ("recall 80 %, 2 % false removes", 0.80, 0.02),
                              ("bruise-like: recall 50 %, 7 % false removes", 0.50, 0.07)):
        n = sum(run(cfg, rng, 0.02, recall, fpr, 3000, None)[0] is not None
                for _ in range(a.runs))
        print(f"weak model ({name}), worker errs 2 %: opened in {n}/{a.runs} runs of 3000 objects")


def _q(xs: list[int], q: float) -> int | None:
    if not xs:
        return None
    return xs[min(len(xs) - 1, int(q * len(xs)))] if len(xs) > 1 else statistics.median(xs)


if __name__ == "__main__":
    main()
