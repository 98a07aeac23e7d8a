"""Prequential score against the observer's own labels: what the daemon can know without ground
truth. Each labelled track is judged by its last prediction made before its label (predict
first, learn afterwards), over tracks predicted after a given belt time."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any


@dataclass
class Prequential:
    judged: int = 0
    correct: int = 0
    unpredicted: int = 0  # labelled tracks with no prediction before the label
    removed: int = 0  # labelled removed
    predicted_removed: int = 0
    true_removed: int = 0

    @property
    def accuracy(self) -> float:
        return self.correct / max(1, self.judged)

    @property
    def recall(self) -> float:
        return self.true_removed / max(1, self.removed)

    @property
    def precision(self) -> float:
        return self.true_removed / max(1, self.predicted_removed)

    @property
    def baseline(self) -> float:
        """Accuracy of never removing anything."""
        return (self.judged - self.removed) / max(1, self.judged)


class PrequentialCounter:
    """Fed the event stream as it is written; predictions are held until their label."""

    def __init__(self, after_s: float, threshold: float) -> None:
        self.after_s = after_s
        self.threshold = threshold
        self.score = Prequential()
        self._last: dict[int, dict[str, Any]] = {}

    def feed(self, events: Iterable[dict[str, Any]]) -> None:
        for e in events:
            kind = e.get("type")
            if kind == "prediction":
                self._last[e["track"]] = e
            elif kind == "label":
                self._judge(e)

    def _judge(self, label: dict[str, Any]) -> None:
        pred = self._last.pop(label["track"], None)
        if pred is not None and pred["t"] > label["t"]:
            pred = None
        if pred is None or pred["t"] < self.after_s:
            if pred is None and label["t"] >= self.after_s:
                self.score.unpredicted += 1
                self.score.judged += 1
                self.score.removed += bool(label["removed"])
            return
        s = self.score
        says = pred["model"] > 0 and pred["p_remove"] >= self.threshold
        removed = bool(label["removed"])
        s.judged += 1
        s.correct += says == removed
        s.removed += removed
        s.predicted_removed += says
        s.true_removed += says and removed
