"""Prequential score against the observer's own labels: what the daemon can know without ground
truth. Each labelled track is judged by its last prediction made before its label (predict
first, learn afterwards), over tracks predicted after a given belt time. The counts and rates are
Table II's (daemon.evaluate.score.AgreementScore), with the labels standing in for the truth."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from daemon.evaluate.score import AgreementScore, tally


class PrequentialCounter:
    """Fed the event stream as it is written; predictions are held until their label."""

    def __init__(self, after_s: float, threshold: float) -> None:
        self.after_s = after_s
        self.threshold = threshold
        self.score = AgreementScore()
        self.unpredicted = 0  # labelled tracks with no prediction before the label: wrong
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
        removed = bool(label["removed"])
        if pred is None:
            if label["t"] >= self.after_s:
                self.unpredicted += 1
                tally(self.score, None, removed)
            return
        if pred["t"] >= self.after_s:
            said = pred["model"] > 0 and pred["p_remove"] >= self.threshold
            tally(self.score, said, removed)
