"""`vegbot score`'s jets section: `reject` events scored as decisions against the task and the
worker, per ground-truth object (a reject belongs to the object its track's detections matched
most, as labels do).

In replay the footage cannot change, so a reject is a decision: what the jets would have taken.
Scored over objects entering the anterior view from the first reject on (the gate's opening) and
from `after_minute`, whichever is later: before the gate opens the jets are not meant to fire."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any


@dataclass
class JetsScore:
    rejects: int = 0  # reject events
    spurious: int = 0  # rejects on tracks that are no object
    first_t: float | None = None  # t of the first reject (the gate opened before it)
    objects: int = 0  # objects entering after the start of the window
    targets: int = 0
    targets_rejected: int = 0
    non_targets_rejected: int = 0  # false fires against the task
    worker_removed: int = 0
    worker_removed_rejected: int = 0
    start_t: float = 0.0

    @property
    def recall(self) -> float:
        return self.targets_rejected / self.targets if self.targets else 0.0

    @property
    def false_fire_rate(self) -> float:
        non = self.objects - self.targets
        return self.non_targets_rejected / non if non else 0.0

    @property
    def precision(self) -> float:
        fired = self.targets_rejected + self.non_targets_rejected
        return self.targets_rejected / fired if fired else 0.0

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "recall": self.recall, "precision": self.precision,
                "false_fire_rate": self.false_fire_rate}

    def lines(self) -> list[str]:
        if self.first_t is None:
            return ["Jets - no reject events"]
        return [
            f"Jets - rejects as decisions, objects entering from t = {self.start_t:.1f} s "
            f"(first reject at {self.first_t:.1f} s)",
            f"  {self.rejects} rejects ({self.spurious} on tracks that are no object), "
            f"{self.objects} objects",
            f"  task: {self.targets_rejected} of {self.targets} targets rejected "
            f"({100 * self.recall:.1f} %), {self.non_targets_rejected} false fires "
            f"({100 * self.false_fire_rate:.2f} % of non-targets), precision "
            f"{100 * self.precision:.1f} %",
            f"  worker: {self.worker_removed_rejected} of {self.worker_removed} objects the "
            "worker removed were rejected",
        ]


def score_jets(truth: Any, events: list[dict[str, Any]],
               track_obj: Mapping[int, tuple[int, int]], after_minute: float) -> JetsScore:
    """track_obj: anterior track -> (object id, votes), from the detection matching."""
    s = JetsScore()
    rejected: set[int] = set()
    for e in events:
        if e["type"] != "reject":
            continue
        s.rejects += 1
        t = float(e.get("t", e.get("t_fire", 0.0)))
        s.first_t = t if s.first_t is None else min(s.first_t, t)
        owner = track_obj.get(int(e["track"]))
        if owner is None:
            s.spurious += 1
        else:
            rejected.add(owner[0])
    if s.first_t is None:
        return s
    s.start_t = max(s.first_t, 60.0 * after_minute)
    for o in truth.objects:
        if not o.frames["anterior"] or o.frames["anterior"][0][0] / truth.fps < s.start_t:
            continue
        s.objects += 1
        hit = o.id in rejected
        s.targets += o.target
        s.targets_rejected += o.target and hit
        s.non_targets_rejected += (not o.target) and hit
        s.worker_removed += o.removed
        s.worker_removed_rejected += o.removed and hit
    return s
