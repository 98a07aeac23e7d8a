"""The replay summary's score against the labels: the ledger's prediction decides each label."""

from daemon.evaluate.prequential import judge_recorded
from daemon.events import judge_stream


def pred(track, t, p, model=1):
    return {"type": "prediction", "track": track, "frame": 0, "t": t, "p_remove": p, "model": model}


def label(track, t, removed):
    return {"type": "label", "track": track, "t": t, "removed": removed}


def test_counts_by_hand():
    c = judge_recorded([
        pred(1, 5.0, 0.9), label(1, 8.0, True),     # before the window: ignored
        pred(2, 11.0, 0.9), label(2, 13.0, True),   # right, removed
        # the last prediction says remove: wrong
        pred(3, 12.0, 0.2), pred(3, 12.5, 0.7), label(3, 14.0, False),
        pred(4, 12.0, 0.9, model=0), label(4, 15.0, True),  # no model yet: says keep, wrong
        label(5, 16.0, False),                      # never predicted: wrong
        pred(6, 17.0, 0.1), label(6, 18.0, False),  # right, kept
    ], after_s=10.0, threshold=0.5)
    s = c.score
    assert (s.judged, s.correct, c.unpredicted) == (5, 2, 1)
    assert (s.actually_removed, s.predicted_removed, s.true_removed) == (2, 2, 1)
    assert s.never_remove == 3 / 5


def test_a_prediction_after_its_label_does_not_count():
    c = judge_recorded([
        label(7, 3.0, True), pred(7, 4.0, 0.99),
        pred(8, 5.0, 0.99),
        label(8, 4.0, True),  # stamped before the prediction: it was not made first
    ], after_s=0.0, threshold=0.5)
    assert (c.score.judged, c.score.correct, c.unpredicted) == (2, 0, 2)


def test_ledger_keeps_late_predictions_apart():
    judged, unlabelled = judge_stream([label(7, 3.0, True), pred(7, 4.0, 0.99), pred(9, 1.0, 0.2)])
    assert judged == {7: None}
    assert set(unlabelled) == {7, 9} and unlabelled[9]["p_remove"] == 0.2
