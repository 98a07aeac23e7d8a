"""Where Table I's errors come from: every missed object and every unmatched detection of a
replay, sorted into kinds, so that work on the detector goes where the errors are.

A missed object is "merged" when a detection lies within its radius but was matched to a
neighbour (two objects seen as one), "off centre" when the nearest detection lies within two
radii, "unseen" otherwise. An unmatched detection is "split" when it lies within an object that
another detection matched (one object seen as two), "near" within two radii of one, "ghost"
otherwise. Each is counted in view or at the edge (its circle crosses the image border), and,
for the simulator's truth, in a touching group or alone. Matching is Table I's (score.py)."""

from __future__ import annotations

import json
import math
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from daemon.evaluate.score import detections_by_frame, match_frame, truth_by_frame
from daemon.evaluate.truth import Truth

CAMERAS = ("anterior", "posterior")


@dataclass
class CameraErrors:
    objects: int = 0  # ground-truth object-frames
    counts: Counter[tuple[str, str, str]] = field(default_factory=Counter)  # (what, kind, where)
    missed_frames: dict[int, list[int]] = field(default_factory=lambda: defaultdict(list))
    seen_frames: Counter[int] = field(default_factory=Counter)  # object -> frames in view

    @property
    def missed(self) -> int:
        return sum(n for (what, _, _), n in self.counts.items() if what == "missed")

    @property
    def false(self) -> int:
        return sum(n for (what, _, _), n in self.counts.items() if what == "false")


def truth_extras(path: str | Path) -> dict[int, dict[str, Any]]:
    """Per object: the raw truth entry, for the kind name and touching group where the simulator
    wrote them (load_truth keeps only what scoring needs). Read after load_truth accepted it."""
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


def report_lines(
    report: dict[str, CameraErrors], extras: dict[int, dict[str, Any]], worst: int
) -> list[str]:
    """Per camera: Table I's accuracy, the error counts by kind, and the `worst` objects by
    missed frames with a frame to look at."""
    out = []
    for cam, e in report.items():
        acc = 100.0 * (e.objects - e.missed) / max(1, e.objects + e.false)
        out.append(f"{cam}: {e.objects} objects, {e.missed} missed, {e.false} false: {acc:.2f}%")
        for (what, kind, place), n in e.counts.most_common():
            out.append(f"  {n:6d}  {what:6s} {kind:10s}  {place}")
        out.append("  objects with the most missed frames:")
        for oid, fs in sorted(e.missed_frames.items(), key=lambda kv: -len(kv[1]))[:worst]:
            info = extras.get(oid, {})
            name = str(info.get("kind_name", info.get("kind", "?")))
            group = info.get("touching_group")
            if group is not None:
                name += f", group {group}"
            out.append(
                f"    object {oid} ({name}): {len(fs)} of {e.seen_frames[oid]} frames,"
                f" e.g. frame {fs[len(fs) // 2]}"
            )
    return out
