#!/usr/bin/env python3
"""What limits the learner on a clip, before any learner setting is tried (issue 13).

    .venv/bin/python tools/learn_ceiling.py --clip DIR --labels rec.npz --events ev.jsonl \\
        [--fit "size=48 net=8,16,64 centre=0" ...] [--steps 3000] [--train-share 0.67] \\
        [--montage crops.png]

1. The label ceiling: how many labels no crop can explain (a defect on the hidden side, the
   worker's own errors), so the best any crop model can score against the task and the labels.
2. Offline fits (`--fit`): the learner's net trained with no schedule at all — balanced batches,
   flips, RMSProp at 1e-3, `--steps` steps on every crop of the first `--train-share` of the
   labelled tracks — and judged per track (mean p over its crops) on the rest, against the task.
   This is what the net can learn from that much data given all the time it wants: if a setting
   fails here, no schedule or memory policy will rescue it. centre=1 feeds the net each crop
   minus its object's own mean colour (black padding excluded): a bruise is a departure from the
   object's colour, whatever the kind.
3. `--montage`: the smallest visible defects' crops as recorded and as the net sees them at 48 px.

DIR is the simulator's folder (truth.json); the recording and events come from
`vegbot replay --dump-labels`. Scratch numbers for a study, not a score: the split is by time,
one seed."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def track_objects(events_path: Path, truth: dict[str, Any]) -> dict[int, dict[str, Any]]:
    """Anterior track -> the truth object most of its detections matched (within its radius)."""
    from daemon.evaluate.score import match_frame

    by_frame: dict[int, list[tuple[int, float, float, float]]] = defaultdict(list)
    for o in truth["objects"]:
        for f, x, y, r in o["frames"]["anterior"]:
            by_frame[int(f)].append((int(o["id"]), float(x), float(y), float(r)))
    dets: dict[int, list[tuple[float, float, int]]] = defaultdict(list)
    with open(events_path) as fh:
        for line in fh:
            if '"detection"' in line and '"anterior"' in line:
                e = json.loads(line)
                dets[int(e["frame"])].append((float(e["cx"]), float(e["cy"]), int(e["track"])))
    votes: dict[int, Counter[int]] = defaultdict(Counter)
    for f, ds in dets.items():
        objs = by_frame.get(f, [])
        for i, j in match_frame(objs, ds):
            votes[ds[j][2]][objs[i][0]] += 1
    objects = {int(o["id"]): o for o in truth["objects"]}
    return {tr: objects[c.most_common(1)[0][0]] for tr, c in votes.items() if c}


def label_ceiling(labels: list[tuple[int, bool, dict[str, Any]]]) -> None:
    n = len(labels)
    hidden = sum(bool(o.get("hidden_defect")) for _, _, o in labels)
    took_sound = sum(said and not o["target"] for _, said, o in labels)
    missed = sum(o["target"] and not said for _, said, o in labels)
    visible = sum(o["target"] and not o.get("hidden_defect") for _, _, o in labels)
    targets = sum(bool(o["target"]) for _, _, o in labels)
    print(f"labels {n}: {targets} defects ({hidden} on the hidden side), worker took "
          f"{took_sound} sound and missed {missed} defects")
    print(f"  a perfect crop model: vs task {100 * (n - hidden) / n:.2f} %, recall "
          f"{100 * visible / max(targets, 1):.1f} %; vs labels "
          f"{100 * (n - hidden - took_sound - missed) / n:.2f} % (all of a crop's errors are "
          "in these)")


def fit(rec: Any, labels: list[tuple[int, bool, dict[str, Any]]], spec: str, steps: int,
        share: float) -> None:
    import torch
    from torch import nn

    from daemon.learn.net import ProduceNet

    opts = dict(kv.split("=", 1) for kv in spec.split())
    size = int(opts.get("size", 48))
    c1, c2, fc = (int(v) for v in opts.get("net", "8,16,64").split(","))
    centre = opts.get("centre", "0") == "1"
    torch.set_num_threads(1)
    torch.manual_seed(0)

    def batch(track_row: np.ndarray) -> torch.Tensor:
        crops = rec.crops[int(track_row[4]) : int(track_row[4]) + int(track_row[5])]
        small = np.stack([cv2.resize(c, (size, size), interpolation=cv2.INTER_AREA)
                          for c in crops])
        return torch.from_numpy(small.transpose(0, 3, 1, 2).astype(np.float32))

    class Centred(nn.Module):
        """The net on each crop minus its object's mean colour (padding excluded), x4."""

        def __init__(self, inner: ProduceNet) -> None:
            super().__init__()
            self.inner = inner

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            mask = (x.amax(1, keepdim=True) > 0).float()
            mean = (x * mask).sum((2, 3), keepdim=True) / mask.sum((2, 3), keepdim=True).clamp(
                min=1)
            d = (x - mean) * mask * (4.0 / 255.0)
            return self.inner.classifier(self.inner.features(d))

    base = ProduceNet(size, 3, c1, c2, fc)
    net: nn.Module = Centred(base) if centre else base
    rows = [r for r, _, _ in labels]
    n_train = int(len(rows) * share)
    xs, ys = [], []
    for i in range(n_train):
        b = batch(rows[i])
        xs.append(b)
        ys += [int(labels[i][1])] * len(b)
    x_all, y_all = torch.cat(xs), torch.tensor(ys)
    pos, neg = torch.nonzero(y_all == 1).flatten(), torch.nonzero(y_all == 0).flatten()
    opt = torch.optim.RMSprop(net.parameters(), lr=1e-3, alpha=0.9, eps=1e-10, weight_decay=1e-4)
    g = torch.Generator().manual_seed(0)
    net.train()
    t0 = time.thread_time()
    for _ in range(steps):
        idx = torch.cat([pos[torch.randint(len(pos), (16,), generator=g)],
                         neg[torch.randint(len(neg), (16,), generator=g)]])
        xb = x_all[idx]
        if torch.rand(1, generator=g) < 0.5:
            xb = xb.flip(3)
        if torch.rand(1, generator=g) < 0.5:
            xb = xb.flip(2)
        loss = nn.functional.cross_entropy(net(xb), y_all[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
    cpu = time.thread_time() - t0
    net.eval()
    prior = float((y_all == 1).float().mean())
    shift = float(np.log(prior / (1 - prior)))
    tally = Counter[str]()
    with torch.no_grad():
        for i in range(n_train, len(rows)):
            logits = net(batch(rows[i]))
            margin = (logits[:, 1] - logits[:, 0]).numpy() + shift
            said = float(np.mean(1 / (1 + np.exp(-margin)))) >= 0.5
            truly = bool(labels[i][2]["target"])
            tally[("t" if said == truly else "f") + ("p" if said else "n")] += 1
    n = sum(tally.values())
    print(f"fit {spec or 'defaults'}: train {n_train} tracks, test {n}; vs task accuracy "
          f"{100 * (tally['tp'] + tally['tn']) / n:.1f} %, recall "
          f"{100 * tally['tp'] / max(tally['tp'] + tally['fn'], 1):.1f} %, precision "
          f"{100 * tally['tp'] / max(tally['tp'] + tally['fp'], 1):.1f} % "
          f"({1000 * cpu / steps:.1f} CPU ms/step)")


def montage(rec: Any, labels: list[tuple[int, bool, dict[str, Any]]], out: Path) -> None:
    defects = sorted(((o["bruise_area"], o["defect_style"], r) for r, _, o in labels
                      if o["target"] and not o.get("hidden_defect") and o.get("bruise_area")),
                     key=lambda d: d[0])
    tiles = []
    for area, style, r in defects[:40:3]:
        crops = rec.crops[int(r[4]) : int(r[4]) + int(r[5])][:4]
        s = crops.shape[1]
        row = np.concatenate([np.concatenate([c, cv2.resize(cv2.resize(
            c, (48, 48), interpolation=cv2.INTER_AREA), (s, s), interpolation=cv2.INTER_NEAREST)],
            1) for c in crops], 1)
        cv2.putText(row, f"{area:.3f} {style}", (2, 10), 0, 0.35, (255, 255, 255), 1)
        tiles.append(row)
    cv2.imwrite(str(out), np.concatenate(tiles, 0))
    print(f"montage: {out} (each crop as recorded, then at 48 px)")


def main() -> int:
    from daemon.learn.recording import LABEL, load_recording

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clip", type=Path, required=True, help="simulator folder (truth.json)")
    ap.add_argument("--labels", type=Path, required=True)
    ap.add_argument("--events", type=Path, required=True)
    ap.add_argument("--fit", action="append", default=[], help='e.g. "size=64 centre=1"')
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--train-share", type=float, default=0.67)
    ap.add_argument("--montage", type=Path)
    a = ap.parse_args()
    truth = json.loads((a.clip / "truth.json").read_text())
    rec = load_recording(a.labels)
    objects = track_objects(a.events, truth)
    labels = [(r, bool(r[3]), objects[int(r[2])]) for r in rec.ops
              if int(r[0]) == LABEL and int(r[2]) in objects]
    label_ceiling(labels)
    for spec in a.fit:
        fit(rec, labels, spec, a.steps, a.train_share)
    if a.montage:
        montage(rec, labels, a.montage)
    return 0


if __name__ == "__main__":
    sys.exit(main())
