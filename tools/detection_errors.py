#!/usr/bin/env python3
"""Where Table I's errors come from: every missed object and every unmatched detection of a
replay, sorted into kinds, so that work on the detector goes where the errors are.

    .venv/bin/python tools/detection_errors.py --truth DIR/truth.json --events ev.jsonl

A missed object is "merged" when a detection lies within its radius but was matched to a
neighbour (two objects seen as one), "off centre" when the nearest detection lies within two
radii, "unseen" otherwise. An unmatched detection is "split" when it lies within an object that
another detection matched (one object seen as two), "near" within two radii of one, "ghost"
otherwise. Each is counted in view or at the edge (its circle crosses the image border), and
for the simulator's truth, in a touching group or alone. The objects with the most missed frames
are listed last, with a frame to look at."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from daemon.errors import VegbotError  # noqa: E402
from daemon.evaluate.score import detections_by_frame, match_frame, truth_by_frame  # noqa: E402
from daemon.evaluate.truth import Truth, load_truth  # noqa: E402
from daemon.events import read_events  # noqa: E402

CAMERAS = ("anterior", "posterior")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--truth", required=True, help="truth.json (the simulator's, or anyone's)")
    p.add_argument("--events", required=True, help="events.jsonl from vegbot replay")
    p.add_argument("--size", default="640x480", help="image size WxH, for 'at the edge'")
    p.add_argument("--worst", type=int, default=10, help="how many objects to list")
    return p.parse_args(argv)


@dataclass
class CameraErrors:
    objects: int = 0  # ground-truth object-frames
    counts: Counter[tuple[str, str, str]] = field(default_factory=Counter)
    missed_frames: dict[int, list[int]] = field(default_factory=lambda: defaultdict(list))
    seen_frames: Counter[int] = field(default_factory=Counter)  # object -> frames in view

    @property
    def missed(self) -> int:
        return sum(n for (what, _, _), n in self.counts.items() if what == "missed")

    @property
    def false(self) -> int:
        return sum(n for (what, _, _), n in self.counts.items() if what == "false")


def _extras(path: str) -> dict[int, dict[str, Any]]:
    """Per object: kind name and touching group, where the simulator wrote them."""
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    return {int(o["id"]): o for o in data["objects"]}


def classify(
    truth: Truth,
    extras: dict[int, dict[str, Any]],
    events: list[dict[str, Any]],
    size: tuple[int, int],
) -> dict[str, CameraErrors]:
    dets = detections_by_frame(events)
    width, height = size

    def where(x: float, y: float, r: float, oid: int) -> str:
        edge = x - r < 0 or y - r < 0 or x + r > width or y + r > height
        group = extras.get(oid, {}).get("touching_group") is not None
        return ("at the edge" if edge else "in view") + (", in a group" if group else ", alone")

    report = {}
    for cam in CAMERAS:
        gt = truth_by_frame(truth, cam)
        e = CameraErrors()
        for f in sorted(set(gt) | set(dets[cam])):
            objs, ds = gt.get(f, []), dets[cam].get(f, [])
            e.objects += len(objs)
            pairs = match_frame(objs, ds)
            hit_o = {i for i, _ in pairs}
            hit_d = {j for _, j in pairs}
            for i, (oid, x, y, r) in enumerate(objs):
                e.seen_frames[oid] += 1
                if i in hit_o:
                    continue
                near = [math.hypot(x - dx, y - dy) / r for dx, dy, _ in ds]
                kind = "unseen"
                if any(d <= 1.0 for d in near):
                    kind = "merged"
                elif any(d <= 2.0 for d in near):
                    kind = "off centre"
                e.counts[("missed", kind, where(x, y, r, oid))] += 1
                e.missed_frames[oid].append(f)
            for j, (dx, dy, _) in enumerate(ds):
                if j in hit_d:
                    continue
                if not objs:
                    e.counts[("false", "ghost", "in view, alone")] += 1
                    continue
                d, oid, x, y, r = min(
                    (math.hypot(x - dx, y - dy) / r, oid, x, y, r) for oid, x, y, r in objs
                )
                kind = "split" if d <= 1.0 else "near" if d <= 2.0 else "ghost"
                e.counts[("false", kind, where(x, y, r, oid))] += 1
        report[cam] = e
    return report


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        print(f"--size {args.size!r}: expected WxH, e.g. 640x480", file=sys.stderr)
        return 2
    try:
        truth = load_truth(args.truth)
        extras = _extras(args.truth)
        report = classify(truth, extras, read_events(args.events), (w, h))
    except VegbotError as e:
        print(f"error: {e}", file=sys.stderr)
        return 65
    for cam, e in report.items():
        acc = 100.0 * (e.objects - e.missed) / max(1, e.objects + e.false)
        print(f"{cam}: {e.objects} objects, {e.missed} missed, {e.false} false: {acc:.2f}%")
        for (what, kind, place), n in e.counts.most_common():
            print(f"  {n:6d}  {what:6s} {kind:10s}  {place}")
        print("  objects with the most missed frames:")
        for oid, fs in sorted(e.missed_frames.items(), key=lambda kv: -len(kv[1]))[: args.worst]:
            info = extras.get(oid, {})
            name = str(info.get("kind_name", info.get("kind", "?")))
            group = info.get("touching_group")
            if group is not None:
                name += f", group {group}"
            print(
                f"    object {oid} ({name}): {len(fs)} of {e.seen_frames[oid]} frames,"
                f" e.g. frame {fs[len(fs) // 2]}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
