import json

import pytest

from daemon.evaluate.score import score
from daemon.evaluate.truth import load_truth


def truth_file(tmp_path):
    data = {
        "fps": 30.0,
        "objects": [
            {
                "id": 1,
                "kind": 1,
                "target": True,
                "removed": True,
                "frames": {"anterior": [[0, 100, 100, 20], [1, 110, 100, 20]], "posterior": []},
            },
            {
                "id": 2,
                "kind": 2,
                "target": False,
                "removed": False,
                "frames": {"anterior": [[1, 300, 200, 20]], "posterior": [[60, 300, 200, 20]]},
            },
            {
                "id": 3,
                "kind": 2,
                "target": False,
                "removed": False,
                "frames": {"anterior": [[100, 300, 200, 20]], "posterior": []},
            },  # ran out of footage
        ],
    }
    p = tmp_path / "truth.json"
    p.write_text(json.dumps(data))
    return p


def det(cam, frame, cx, cy, track):
    return {
        "type": "detection",
        "camera": cam,
        "frame": frame,
        "t": frame / 30,
        "cx": cx,
        "cy": cy,
        "w": 30,
        "h": 30,
        "angle": 0,
        "track": track,
    }


def test_table_one_and_labels_by_hand(tmp_path):
    truth = load_truth(truth_file(tmp_path))
    events = [
        det("anterior", 0, 105, 100, 7),  # within 20 px of object 1
        det("anterior", 1, 140, 100, 7),  # 30 px off: false, and object 1 missed in frame 1
        det("anterior", 1, 301, 199, 8),
        det("anterior", 5, 500, 400, 9),  # nothing there
        det("posterior", 60, 300, 210, 20),
        {"type": "label", "track": 7, "removed": True, "frame": 60, "t": 2.0},
        {"type": "label", "track": 8, "removed": True, "frame": 60, "t": 2.0},  # wrong
        {"type": "label", "track": 9, "removed": False, "frame": 60, "t": 2.0},  # no object
    ]
    s = score(truth, events)
    a = s.detection["anterior"]
    assert (a.objects, a.matched, a.false) == (4, 2, 2)
    assert a.accuracy == pytest.approx(2 / 6)
    assert s.detection["posterior"].accuracy == 1.0
    lab = s.labels
    # Object 3 never had time to reach the posterior view: not judged.
    assert (lab.judged, lab.correct, lab.spurious, lab.unlabelled) == (2, 1, 1, 0)
    assert lab.accuracy == pytest.approx(1 / 3)
    assert lab.recall == 1.0 and lab.precision == 0.5


def obj(i, anterior, posterior=(), removed=False, complete=None):
    o = {"id": i, "kind": 1, "target": removed, "removed": removed,
         "frames": {"anterior": [list(f) for f in anterior],
                    "posterior": [list(f) for f in posterior]}}
    if complete is not None:
        o["complete"] = complete
    return o


def write_truth(tmp_path, objects, size=(640, 480)):
    data = {"fps": 30.0, "objects": objects}
    if size is not None:
        data["width"], data["height"] = size
    p = tmp_path / "truth.json"
    p.write_text(json.dumps(data))
    return load_truth(p)


def test_centre_in_view_neither_counts_nor_penalises_a_centre_outside(tmp_path):
    truth = write_truth(tmp_path, [
        # Entering from the left: centre outside in frame 0, inside in frames 1 and 2.
        obj(1, [(0, -8, 200, 20), (1, 5, 200, 20), (2, 639, 200, 20)]),
        # Leaving at the bottom: centre outside in frame 1 (and not detected there).
        obj(2, [(0, 300, 470, 20), (1, 300, 485, 20)]),
    ])
    events = [
        det("anterior", 0, -5, 200, 7),  # matches object 1 while its centre is outside
        det("anterior", 1, 8, 200, 7),
        det("anterior", 2, 100, 100, 8),  # nothing there: false both ways (object 1 missed)
        det("anterior", 0, 300, 468, 9),
    ]
    s = score(truth, events)
    strict, view = s.detection["anterior"], s.detection_in_view["anterior"]
    assert (strict.objects, strict.matched, strict.false) == (5, 3, 1)
    assert strict.accuracy == pytest.approx(3 / 6)
    # In view: frames 1, 2 of object 1 and frame 0 of object 2; the match at frame 0 is neutral.
    assert (view.objects, view.matched, view.false) == (3, 2, 1)
    assert view.accuracy == pytest.approx(2 / 4)


def test_centre_in_view_needs_the_image_size(tmp_path):
    truth = write_truth(tmp_path, [obj(1, [(0, -8, 200, 20), (1, 5, 200, 20)])], size=None)
    events = [det("anterior", 0, -5, 200, 7), det("anterior", 1, 8, 200, 7)]
    assert score(truth, events).detection_in_view is None
    view = score(truth, events, size=(640, 480)).detection_in_view["anterior"]
    assert (view.objects, view.matched, view.false) == (1, 1, 0)
    assert "image size unknown" in "\n".join(score(truth, events).lines())


def test_one_track_per_object_by_hand(tmp_path):
    a = [(0, 100, 100, 20), (1, 110, 100, 20), (2, 120, 100, 20)]
    truth = write_truth(tmp_path, [
        obj(1, a, complete=True),  # two labelled tracks: one extra
        obj(2, [(f, x, 300, 20) for f, x, _, _ in a], complete=True),  # exactly one
        obj(3, [(5, 400, 200, 20)], complete=True),  # never labelled
        obj(4, [(9, 500, 200, 20)], complete=False),  # passage not complete: not counted
    ])
    events = [
        det("anterior", 0, 100, 100, 11), det("anterior", 1, 110, 100, 11),
        det("anterior", 2, 120, 100, 12),  # a second track on object 1
        *(det("anterior", f, x, 300, 21) for f, x, _, _ in a),
        det("anterior", 9, 500, 200, 41),
        det("anterior", 7, 50, 450, 51),  # no object
        *({"type": "label", "track": tr, "removed": False, "frame": 60, "t": 2.0}
          for tr in (11, 12, 21, 41, 51)),
    ]
    one = score(truth, events).one_track
    assert (one.objects, one.exactly_one, one.unlabelled, one.extra, one.stray) == (3, 1, 1, 1, 1)
    assert one.figure == pytest.approx(1 / (3 + 1 + 1))
    # Object 1's second track unlabelled: object 1 now has exactly one.
    fewer = [e for e in events if not (e["type"] == "label" and e["track"] == 12)]
    assert score(truth, fewer).one_track.figure == pytest.approx(2 / (3 + 0 + 1))


def test_score_command_prints_strict_in_view_and_one_track(tmp_path, capsys):
    from daemon.cli import main

    write_truth(tmp_path, [obj(1, [(0, -8, 200, 20), (1, 5, 200, 20)], complete=True)])
    events = tmp_path / "events.jsonl"
    rows = [det("anterior", 0, -5, 200, 7), det("anterior", 1, 8, 200, 7),
            {"type": "label", "track": 7, "removed": False, "frame": 60, "t": 2.0}]
    events.write_text("".join(json.dumps(e) + "\n" for e in rows))
    args = ["score", "--truth", str(tmp_path / "truth.json"), "--events", str(events)]
    assert main(args) == 0
    out = capsys.readouterr().out
    row = next(line.split() for line in out.splitlines() if line.strip().startswith("anterior"))
    assert row == ["anterior", "2", "2", "0", "100.00%", "1", "1", "0", "100.00%"]
    assert "1 of 1 complete objects carry exactly one labelled anterior track: 100.00%" in out
    assert main([*args, "--size", "640by480"]) == 78
    assert "--size must be WIDTHxHEIGHT" in capsys.readouterr().err
