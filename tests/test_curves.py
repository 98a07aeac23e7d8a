"""Learning curves: the moving-window numbers by hand, and the PNG they draw."""

import importlib.util
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from daemon.curves import moving_curve, write_curve
from daemon.score import ObjectRecord
from tests.test_score_table2 import write_clip

ROOT = Path(__file__).resolve().parents[1]


def rec(i, t, removed, p, judged=True):
    return ObjectRecord(i, t, removed, removed, p, 1, t + 2.0, judged)


RECORDS = [
    rec(3, 20.0, False, 0.1),  # right
    rec(1, 0.0, True, 0.9),  # right, removed
    rec(2, 10.0, True, 0.2),  # wrong, removed
    rec(4, 30.0, False, None),  # predicted nothing: wrong
    rec(5, 40.0, True, 0.7, judged=False),  # never judged: left out
]


def test_moving_window_of_objects():
    c = moving_curve(RECORDS, window_objects=2)
    assert c.minutes.tolist() == pytest.approx([0.0, 10 / 60, 20 / 60, 30 / 60])
    assert c.size.tolist() == [1, 2, 2, 2]
    assert c.error.tolist() == pytest.approx([0.0, 0.5, 0.5, 0.5])
    assert c.recall[:2].tolist() == pytest.approx([1.0, 0.5])
    assert c.recall[2] == 0.0 and math.isnan(c.recall[3])  # no removed object in the window
    assert c.never_remove.tolist() == pytest.approx([1.0, 1.0, 0.5, 0.0])


def test_moving_window_of_seconds():
    c = moving_curve(RECORDS, window_s=15.0)  # (t - 15, t]
    assert c.size.tolist() == [1, 2, 2, 2]
    c = moving_curve(RECORDS, window_s=25.0)
    assert c.size.tolist() == [1, 2, 3, 3]
    assert c.error.tolist() == pytest.approx([0.0, 0.5, 1 / 3, 2 / 3])
    assert c.accuracy[-1] == pytest.approx(1 / 3)


def test_threshold_and_target():
    c = moving_curve(RECORDS, window_objects=10, threshold=0.95)  # object 1 now said kept
    assert c.error[-1] == pytest.approx(3 / 4)
    other = [ObjectRecord(1, 0.0, True, False, 0.1, 1, 2.0, True)]  # the worker erred
    assert moving_curve(other, against="removed").error.tolist() == [1.0]
    assert moving_curve(other, against="target").error.tolist() == [0.0]
    with pytest.raises(ValueError):
        moving_curve(other, against="kind")


def test_curve_png_overlays_runs(tmp_path):
    rng = np.random.default_rng(1)
    runs = {
        f"run {k}": [
            rec(i, 0.5 * i, bool(rng.random() < 0.15), float(rng.random())) for i in range(300)
        ]
        for k in range(3)
    }
    out = write_curve(runs, tmp_path / "curve.png", "three runs", mark_minute=1.0)
    assert out == tmp_path / "curve.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = cv2.imread(str(out))
    assert img is not None and img.shape == (650, 900, 3)
    assert img.std() > 10  # something is drawn on it
    assert not list(tmp_path.glob("*.tmp"))


def test_empty_runs_still_draw(tmp_path):
    out = write_curve({}, tmp_path / "none.png", "")
    assert cv2.imread(str(out)) is not None
    out = write_curve({"empty": []}, tmp_path / "empty.png", "")
    assert cv2.imread(str(out)) is not None


def test_cli(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("curves_cli", ROOT / "tools" / "curves.py")
    assert spec is not None and spec.loader is not None
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    tp, ep, _ = write_clip(tmp_path)
    out = tmp_path / "c.png"
    argv = ["--truth", str(tp), "--events", str(ep), "--label", "mine", "--events", str(ep)]
    assert cli.main([*argv, "--out", str(out), "--after-minute", "1", "--window", "30"]) == 0
    text = capsys.readouterr().out
    assert "mine" in text and "events" in text and "28.57%" in text
    assert cv2.imread(str(out)).shape == (650, 900, 3)
    assert cli.main(["--truth", str(tmp_path / "nope.json"), "--events", str(ep),
                     "--out", str(out)]) == 65  # fmt: skip
