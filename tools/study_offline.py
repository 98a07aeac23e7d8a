#!/usr/bin/env python3
"""The learner's own net (daemon/learn/net.py build_net, its colour input included) trained
offline on a recording's labelled crops for as many steps as asked: is it the schedule, the
epochs or the net that limits a task?

    .venv/bin/python tools/study_offline.py --clip DIR --labels rec.npz --events ev.jsonl \\
        [--set KEY=VALUE ...] [--steps 1000,3000,12000] [--transpose] [--train-share 0.67] \\
        [--train-start 0]

Balanced batches of `batch` crops, each flipped left-right and up-down at random (and, with
--transpose, transposed too: the eight symmetries of the square), RMSProp at the settings' lr,
on every crop of the first --train-share of the labelled tracks in time order (less the first
--train-start of them: the same held-out tracks with less data). At each step
count it judges the rest per track (mean p over its crops, with the prior shift to the training
share) against the task (truth.json), and the last 300 training tracks against their labels:
what the net fits against what it generalises. tools/learn_ceiling.py matches tracks to truth."""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def main(argv: list[str] | None = None) -> int:
    import torch
    from learn_ceiling import track_objects

    from daemon.learn.augment import Jitter, jitter, mix_within_class
    from daemon.learn.net import build_net
    from daemon.learn.recording import LABEL, load_recording
    from daemon.learn.study import describe, learn_config
    from daemon.serve.preprocess import prepare, to_nchw

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--clip", type=Path, required=True, help="simulator folder (truth.json)")
    p.add_argument("--labels", required=True)
    p.add_argument("--events", type=Path, required=True)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--steps", default="1000,3000,12000")
    p.add_argument("--transpose", action="store_true")
    p.add_argument("--padding", default="zeros", choices=("zeros", "border", "reflection"),
                   help="what a jitter turn brings in at the corners (the learner: zeros)")
    p.add_argument("--tta", action="store_true",
                   help="judge each crop as the mean p of its four flips")
    p.add_argument("--average", action="store_true",
                   help="judge the weight average at the settings' average_decay, as served")
    p.add_argument("--train-share", type=float, default=0.67)
    p.add_argument("--train-start", type=float, default=0.0)
    a = p.parse_args(argv)
    truth = json.loads((a.clip / "truth.json").read_text())
    rec = load_recording(a.labels)
    cfg = learn_config(rec.meta["learn"], a.set)
    objects = track_objects(a.events, truth)
    labels = [(r, bool(r[3]), objects[int(r[2])]) for r in rec.ops
              if int(r[0]) == LABEL and int(r[2]) in objects]
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(1)
    net = build_net(cfg)
    crops = [prepare(list(rec.crops_of(r)), cfg.input_size) for r, _, _ in labels]
    n_train = int(len(labels) * a.train_share)
    first = int(len(labels) * a.train_start)
    x = torch.from_numpy(to_nchw(np.concatenate(crops[first:n_train])))
    y = torch.tensor(np.concatenate([np.full(len(c), int(lab)) for (_, lab, _), c in
                                     zip(labels[first:n_train], crops[first:n_train],
                                         strict=True)]))
    pos, neg = torch.nonzero(y == 1).flatten(), torch.nonzero(y == 0).flatten()
    opt = torch.optim.RMSprop(net.parameters(), lr=cfg.lr, alpha=cfg.beta, eps=cfg.eps,
                              weight_decay=cfg.l2)
    g = torch.Generator().manual_seed(cfg.seed)
    # Its own generator, drawn from only when jitter is set: the flips' draws, and so the
    # default result, are those of the tool before jitter existed.
    jit = Jitter(cfg.jitter_degrees, cfg.jitter_scale, cfg.jitter_shift, cfg.jitter_gain,
                 a.padding)
    jrng = np.random.default_rng(cfg.seed)
    prior = float((y == 1).float().mean())
    shift = float(np.log(prior / (1 - prior)))

    # The served net: the weights' moving average, warmed up as the trainer's _update_average.
    avg = copy.deepcopy(net) if a.average and cfg.average_decay > 0 else None

    def update_average(n: int) -> None:
        if avg is None:
            return
        d = min(cfg.average_decay, (1 + n) / (10 + n))
        with torch.no_grad():
            for pa, pw in zip(avg.parameters(), net.parameters(), strict=True):
                pa.lerp_(pw, 1.0 - d)
            for ba, bw in zip(avg.buffers(), net.buffers(), strict=True):
                ba.copy_(bw)

    def judge(lo: int, hi: int, against: str) -> str:
        judged = avg if avg is not None else net
        net.eval()
        tally: dict[str, int] = {"tp": 0, "tn": 0, "fp": 0, "fn": 0}
        with torch.no_grad():
            for i in range(lo, hi):
                xi = torch.from_numpy(to_nchw(crops[i]))
                views = [xi, xi.flip(3), xi.flip(2), xi.flip(2).flip(3)] if a.tta else [xi]
                z = judged.eval()(torch.cat(views))
                m = (z[:, 1] - z[:, 0]).numpy() + shift
                said = float(np.mean(1 / (1 + np.exp(-m)))) >= 0.5
                obj: dict[str, Any] = labels[i][2]
                truly = bool(obj["target"]) if against == "task" else labels[i][1]
                tally[("t" if said == truly else "f") + ("p" if said else "n")] += 1
        net.train()
        n = sum(tally.values())
        return (f"{100 * (tally['tp'] + tally['tn']) / n:.1f} %, recall "
                f"{100 * tally['tp'] / max(1, tally['tp'] + tally['fn']):.1f} %, precision "
                f"{100 * tally['tp'] / max(1, tally['tp'] + tally['fp']):.1f} % of {n}")

    half = cfg.batch // 2
    net.train()
    done = 0
    cpu = 0.0
    extra = "".join(f" {k}" for k in ("transpose", "tta", "average") if getattr(a, k))
    extra += f" padding={a.padding}" if a.padding != "zeros" else ""
    print(f"{describe(cfg, rec.meta['learn'])}{extra}: train "
          f"{n_train - first} tracks ({len(y)} crops), test {len(labels) - n_train}")
    for target in (int(s) for s in a.steps.split(",")):
        t0 = time.thread_time()
        while done < target:
            idx = torch.cat([pos[torch.randint(len(pos), (half,), generator=g)],
                             neg[torch.randint(len(neg), (cfg.batch - half,), generator=g)]])
            xb = x[idx]
            for dim in (3, 2):
                f = torch.rand(len(idx), generator=g) < 0.5
                xb = torch.where(f[:, None, None, None], xb.flip(dim), xb)
            if a.transpose:
                f = torch.rand(len(idx), generator=g) < 0.5
                xb = torch.where(f[:, None, None, None], xb.transpose(2, 3), xb)
            if jit.active:
                xb = jitter(xb, jrng, jit)
            if cfg.mix_within_class:
                xb = mix_within_class(xb, y[idx], jrng, cfg.mix_within_class)
            loss = torch.nn.functional.cross_entropy(net(xb), y[idx],
                                                     label_smoothing=cfg.label_smoothing)
            opt.zero_grad()
            loss.backward()
            opt.step()
            update_average(done)
            done += 1
        cpu += time.thread_time() - t0
        print(f"  {done} steps ({done * cfg.batch / len(y):.1f} epochs, {1000 * cpu / done:.1f} "
              f"CPU ms/step): held-out tracks vs task {judge(n_train, len(labels), 'task')}; "
              f"last 300 training tracks vs labels {judge(n_train - 300, n_train, 'labels')}",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
