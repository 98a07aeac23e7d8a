"""`vegbot errors`: Table I's misses and false detections sorted into kinds."""

import json
import subprocess
import sys


def vegbot_errors(*args):
    return subprocess.run(
        [sys.executable, "-m", "daemon", "errors", *args], capture_output=True, text=True
    )


def det(frame, cx, cy, track, camera="anterior"):
    return {
        "type": "detection",
        "camera": camera,
        "frame": frame,
        "t": frame / 30.0,
        "cx": cx,
        "cy": cy,
        "w": 20,
        "h": 20,
        "angle": 0.0,
        "track": track,
    }


def test_errors_are_sorted_into_kinds(tmp_path):
    # Frame 0: objects 1 and 2 touch and are seen as one detection on object 1 (2 is merged).
    # Frame 1: object 3 alone is seen as two detections (a split), and one far off (a ghost).
    objects = [
        {
            "id": 1,
            "kind": 1,
            "kind_name": "tomato",
            "touching_group": 0,
            "target": False,
            "removed": False,
            "frames": {"anterior": [[0, 100.0, 100.0, 20.0]], "posterior": []},
        },
        {
            "id": 2,
            "kind": 2,
            "kind_name": "orange",
            "touching_group": 0,
            "target": False,
            "removed": False,
            "frames": {"anterior": [[0, 130.0, 100.0, 20.0]], "posterior": []},
        },
        {
            "id": 3,
            "kind": 3,
            "kind_name": "plum",
            "target": False,
            "removed": False,
            "frames": {"anterior": [[1, 300.0, 200.0, 20.0]], "posterior": []},
        },
    ]
    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps({"fps": 30.0, "objects": objects}))
    events = tmp_path / "ev.jsonl"
    rows = [
        det(0, 112.0, 100.0, 1),
        det(1, 295.0, 200.0, 2),
        det(1, 310.0, 200.0, 3),
        det(1, 500.0, 300.0, 4),
    ]
    events.write_text("".join(json.dumps(r) + "\n" for r in rows))
    r = vegbot_errors("--truth", str(truth), "--events", str(events))
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "anterior: 3 objects, 1 missed, 2 false: 40.00%" in out
    assert "1  missed merged      in view, in a group" in out
    assert "1  false  split       in view, alone" in out
    assert "1  false  ghost       in view, alone" in out
    assert "object 2 (orange, group 0): 1 of 1 frames, e.g. frame 0" in out


def test_bad_size_is_one_line(tmp_path):
    r = vegbot_errors("--truth", "t.json", "--events", "e.jsonl", "--size", "big")
    assert r.returncode == 78
    assert r.stderr.strip() == "vegbot: --size 'big': expected WxH, e.g. 640x480"


def test_missing_truth_is_one_line(tmp_path):
    r = vegbot_errors("--truth", str(tmp_path / "t.json"), "--events", "e.jsonl")
    assert r.returncode == 65
    assert r.stderr.strip() == f"vegbot: {tmp_path / 't.json'}: truth file not found"
