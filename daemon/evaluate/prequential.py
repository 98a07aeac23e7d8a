"""Prequential score against the observer's own labels: what the daemon can know without ground
truth. Each labelled track is judged by the prediction the pipeline's ledger gives it (its last
before the label: predict first, learn afterwards), over tracks predicted after a given belt
time. The counts and rates are Table II's (daemon.evaluate.score.AgreementScore), with the labels
standing in for the truth."""

from __future__ import annotations

from typing import Any

from daemon.evaluate.score import AgreementScore, tally
from daemon.events import PredictionEvent, judge_stream


class PrequentialCounter:
    def __init__(self, after_s: float, threshold: float) -> None:
        self.after_s = after_s
        self.threshold = threshold
        self.score = AgreementScore()
        self.unpredicted = 0  # labelled tracks with no prediction before the label: wrong

    def judge(self, removed: bool, label_t: float, prediction: PredictionEvent | None) -> None:
        if prediction is None:
            if label_t >= self.after_s:
                self.unpredicted += 1
                tally(self.score, None, removed)
            return
        if prediction["t"] >= self.after_s:
            said = prediction["model"] > 0 and prediction["p_remove"] >= self.threshold
            tally(self.score, said, removed)



def judge_recorded(
    events: list[dict[str, Any]], after_s: float, threshold: float
) -> PrequentialCounter:
    """The same score from a recorded event stream (what replay computed as it ran)."""
    counter = PrequentialCounter(after_s, threshold)
    judged, _ = judge_stream(events)
    for e in events:
        if e["type"] == "label":
            counter.judge(bool(e["removed"]), float(e["t"]), judged[int(e["track"])])
    return counter
