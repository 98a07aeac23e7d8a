"""Table II (selective identification) on hand-made truth and events, numbers worked by hand."""

import json

import pytest

from daemon.cli import main
from daemon.evaluate.score import object_records, score, score_selection
from daemon.evaluate.truth import load_truth

FPS = 30.0

# id: (entry frame, removed by the worker, target of the task,
#      predictions as (t, p_remove, model), label t)
OBJECTS = {
    1: (0, True, True, [(0.5, 0.8, 1)], 2.0),  # enters before minute 1
    2: (1800, True, True, [(60.1, 0.2, 1), (60.5, 0.9, 1), (63.0, 0.1, 1)], 62.0),
    3: (2100, False, False, [(70.2, 0.7, 1)], 72.0),
    4: (2400, True, False, [(80.2, 0.3, 2)], 82.0),  # the worker erred: removed a good one
    5: (2700, False, True, [(90.2, 0.6, 2)], 92.0),  # the worker erred: missed a bad one
    6: (3000, False, False, [(103.0, 0.0, 2)], 102.0),  # only predicted after its label
    7: (3300, False, False, [(110.2, 0.5, 0)], 112.0),  # on the threshold, no model yet
    8: (6000, False, False, [(200.2, 0.1, 3)], 202.0),  # after minute 3
}
TRACK = 100  # anterior track of object i is TRACK + i


def write_clip(tmp_path, objects=OBJECTS, predictions=True):
    """truth.json and events.jsonl: every object is seen in two anterior frames by its own
    track; kept objects show up in the posterior view 59 frames later."""
    truth, events = [], []
    for oid, (f0, removed, target, preds, label_t) in objects.items():
        ant = [[f0, 100.0, 100.0, 20.0], [f0 + 1, 110.0, 100.0, 20.0]]
        post = [] if removed else [[f0 + 60, 100.0, 100.0, 20.0]]
        truth.append(
            {
                "id": oid,
                "kind": 1 if target else 2,
                "target": target,
                "removed": removed,
                "frames": {"anterior": ant, "posterior": post},
            }
        )
        for f, x, y, _ in ant:
            events.append(det(f, x + 2, y, TRACK + oid))
        if predictions:
            events += [pred(TRACK + oid, p, model, t) for t, p, model in preds]
        events.append(
            {
                "type": "label",
                "track": TRACK + oid,
                "removed": removed,
                "frame": int(label_t * FPS),
                "t": label_t,
            }
        )
    events.sort(key=lambda e: e["t"])
    tp, ep = tmp_path / "truth.json", tmp_path / "events.jsonl"
    tp.write_text(json.dumps({"fps": FPS, "objects": truth}))
    ep.write_text("".join(json.dumps(e) + "\n" for e in events))
    return tp, ep, events


def pred(track, p, model, t):
    return {
        "type": "prediction",
        "track": track,
        "p_remove": p,
        "model": model,
        "frame": int(t * FPS),
        "t": t,
    }


def det(frame, cx, cy, track):
    return {
        "type": "detection",
        "camera": "anterior",
        "frame": frame,
        "t": frame / FPS,
        "cx": cx,
        "cy": cy,
        "w": 30,
        "h": 30,
        "angle": 0,
        "track": track,
    }


def test_records_take_the_last_prediction_before_the_label(tmp_path):
    tp, _, events = write_clip(tmp_path)
    recs = {r.id: r for r in object_records(load_truth(tp), events)}
    assert set(recs) == set(OBJECTS)
    b = recs[2]
    assert (b.t_enter, b.removed, b.target, b.label_t) == (60.0, True, True, 62.0)
    assert (b.p_remove, b.model) == (0.9, 1)  # not 0.1: that one came after the label
    assert recs[6].p_remove is None and recs[6].label_t == 102.0
    assert recs[7].model == 0
    assert all(r.judged for r in recs.values())


def test_table_two_by_hand(tmp_path):
    tp, _, events = write_clip(tmp_path)
    s = score(load_truth(tp), events, after_minute=1)
    sel = s.selection
    assert sel is not None
    # Objects 2..8 (object 1 entered at t = 0). Said removed: 2, 3, 5, 7 (0.5 >= 0.5);
    # kept: 4, 8; nothing: 6.
    assert (sel.judged, sel.unpredicted, sel.model_zero) == (7, 1, 1)
    w = sel.worker  # removed by the worker: 2, 4
    assert (w.judged, w.correct, w.true_removed, w.predicted_removed, w.actually_removed) == (
        7, 2, 1, 4, 2,
    )  # fmt: skip
    assert w.accuracy == pytest.approx(2 / 7)
    assert (w.recall, w.precision) == (pytest.approx(1 / 2), pytest.approx(1 / 4))
    assert w.never_remove == pytest.approx(5 / 7)
    t = sel.task  # targets: 2, 5; right: 2, 4, 5, 8
    assert (t.correct, t.true_removed, t.actually_removed) == (4, 2, 2)
    assert t.accuracy == pytest.approx(4 / 7)
    assert (t.recall, t.precision) == (pytest.approx(1.0), pytest.approx(2 / 4))
    assert t.never_remove == pytest.approx(5 / 7)
    assert (s.predictions, s.predictions_model_zero, s.predictions_spurious) == (10, 1, 0)


def test_window_and_threshold(tmp_path):
    tp, _, events = write_clip(tmp_path)
    recs = object_records(load_truth(tp), events)
    until = score_selection(recs, after_minute=1, until_minute=3)  # drops object 8
    assert until.judged == 6
    assert until.worker.accuracy == pytest.approx(1 / 6)
    assert until.worker.never_remove == pytest.approx(4 / 6)
    everything = score_selection(recs, after_minute=0)  # object 1 too: removed, said removed
    assert everything.judged == 8
    assert (everything.worker.correct, everything.worker.true_removed) == (3, 2)
    assert everything.worker.recall == pytest.approx(2 / 3)
    strict = score_selection(recs, after_minute=1, threshold=0.6)  # object 7 now kept
    assert (strict.worker.correct, strict.worker.predicted_removed) == (3, 3)
    assert strict.worker.precision == pytest.approx(1 / 3)


def test_default_window_starts_at_minute_ten(tmp_path):
    tp, _, events = write_clip(tmp_path)
    sel = score(load_truth(tp), events).selection
    assert sel is not None and sel.after_minute == 10 and sel.judged == 0
    assert any("no judged object" in line for line in score(load_truth(tp), events).lines())


def test_prediction_on_a_fragment_of_the_labelled_object(tmp_path):
    """An object whose strongest track was labelled is scored from that track's predictions,
    not from a weaker fragment's."""
    tp, _, events = write_clip(tmp_path, {2: OBJECTS[2]})
    # The tracker broke object 2 in two: its second frame went to an unlabelled track 555,
    # whose (later, still before the label) prediction says "kept".
    events = [e for e in events if not (e["type"] == "detection" and e["frame"] == 1801)]
    events += [
        det(1801, 112, 100, 555),
        pred(555, 0.0, 1, 61.9),
    ]
    recs = object_records(load_truth(tp), events)
    assert recs[0].p_remove == 0.9
    assert score(load_truth(tp), events).predictions_spurious == 0


def test_no_predictions_says_so(tmp_path):
    tp, _, events = write_clip(tmp_path, predictions=False)
    s = score(load_truth(tp), events)
    assert s.selection is None and s.as_dict()["selection"] is None
    assert s.lines()[-1].startswith("Table II - no prediction events")


def test_cli_prints_and_dumps_table_two(tmp_path, capsys):
    tp, ep, _ = write_clip(tmp_path)
    args = ["score", "--truth", str(tp), "--events", str(ep), "--after-minute", "1"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "Table I" in out and "Table II" in out
    worker = next(line for line in out.splitlines() if line.strip().startswith("worker"))
    assert worker.split() == ["worker", "2", "28.57%", "50.00%", "25.00%", "71.43%"]
    assert main([*args, "--until-minute", "3", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["selection"]["judged"] == 6 and d["selection"]["until_minute"] == 3
    assert d["selection"]["task"]["accuracy"] == pytest.approx(3 / 6)
    assert d["predictions"]["model_zero"] == 1
    assert main([*args, "--until-minute", "0.5"]) == 78
    assert "--until-minute" in capsys.readouterr().err
