#!/usr/bin/env python3
"""How often the learner's schedule trains on each labelled crop: the recording's labels run
through the learner's own memory (daemon/learn/memory.py TrainingMemory) and step schedule (a
step every step_every_frames anterior frames once a label exists), with each crop replaced by its
number, so a batch says which crops it drew. No net is trained; it takes seconds.

    .venv/bin/python tools/study_draws.py --labels rec.npz [--set KEY=VALUE ...]

It prints steps and labels per belt-second, crops per label, and the draws per labelled crop and
per labelled object for each class (mean and median): the epochs the schedule gives its data."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv: list[str] | None = None) -> int:
    from daemon.learn.memory import TrainingMemory
    from daemon.learn.recording import LABEL, TICK, load_recording
    from daemon.learn.study import describe, learn_config

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--labels", required=True, help="a recording (vegbot replay --dump-labels)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args(argv)
    rec = load_recording(args.labels)
    cfg = learn_config(rec.meta["learn"], args.set)
    mem = TrainingMemory(cfg.buffer_frames, cfg.memory_per_class, cfg.recent_fraction)
    rng = np.random.default_rng(cfg.seed)
    draws: list[int] = []
    label_of: list[int] = []
    objects = [0, 0]
    last: int | None = None
    steps = 0
    for row in rec.ops:
        kind, frame = int(row[0]), int(row[1])
        if kind == LABEL:
            removed = bool(row[3])
            ids = np.arange(len(draws), len(draws) + int(row[5]))[:, None]
            draws += [0] * len(ids)
            label_of += [int(removed)] * len(ids)
            objects[int(removed)] += 1
            mem.add(frame, removed, ids)
        elif kind == TICK and objects != [0, 0]:
            if last is not None and frame - last < cfg.step_every_frames:
                continue
            last = frame
            mem.advance(frame)
            if not mem.ready():
                continue
            picked, _ = mem.batch(cfg.batch, rng)
            steps += 1
            for i in picked[:, 0]:
                draws[int(i)] += 1
    ticks = rec.t[rec.ops[:, 0] == TICK]
    belt = float(ticks[-1] - ticks[0])
    d, c = np.asarray(draws), np.asarray(label_of)
    print(f"{describe(cfg, rec.meta['learn'])}: {belt:.0f} belt-s, {steps} steps "
          f"({steps / belt:.2f} a belt-second, {steps * cfg.batch / belt:.0f} crops drawn), "
          f"{sum(objects)} labels ({sum(objects) / belt:.2f} a belt-second, "
          f"{len(d) / max(1, sum(objects)):.1f} crops each, "
          f"{len(d) / belt:.1f} crops a belt-second)")
    for k, name in ((0, "kept"), (1, "removed")):
        dk = d[c == k]
        if len(dk):
            print(f"  {name:8} {objects[k]:5} objects: draws per crop mean {dk.mean():.1f}, median "
                  f"{np.median(dk):.0f}; per object {dk.sum() / objects[k]:.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
