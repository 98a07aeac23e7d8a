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
