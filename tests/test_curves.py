"""Learning curves: the moving-window numbers by hand, and the PNG they draw."""

import json
import math
import sys

import cv2
import numpy as np
import pytest

from daemon.cli import main as vegbot
from daemon.evaluate.curves import moving_curve, write_curve
from daemon.evaluate.score import ObjectRecord
from daemon.evaluate.sweep import absolute_source, sweep_config
from daemon.evaluate.toml_out import dump_toml
from tests.test_score_table2 import write_clip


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


def test_curves_command(tmp_path, capsys):
    tp, ep, _ = write_clip(tmp_path)
    out = tmp_path / "c.png"
    argv = ["curves", "--truth", str(tp), "--events", str(ep), "--label", "mine"]
    argv += ["--events", str(ep), "--out", str(out), "--after-minute", "1", "--window", "30"]
    assert vegbot(argv) == 0
    rows = {line.split()[0]: line.split()[1:] for line in capsys.readouterr().out.splitlines()}
    assert rows["mine"] == rows["events"] == ["7", "28.57%", "50.00%", "25.00%"]
    assert rows["wrote"] == [str(out)]
    assert cv2.imread(str(out)).shape == (650, 900, 3)
    missing = ["curves", "--truth", str(tmp_path / "nope.json"), "--events", str(ep)]
    assert vegbot([*missing, "--out", str(tmp_path / "d.png")]) == 65
    assert "nope.json: truth file not found" in capsys.readouterr().err
    assert not (tmp_path / "d.png").exists()
    assert vegbot([*argv, "--label", "one", "--label", "too many"]) == 78
    assert capsys.readouterr().err.strip() == "vegbot: --label: 3 names for 2 --events"


# ----- vegbot sweep ----------------------------------------------------------------------------

SCENE = """\
# Written by `vegbot simulate`; nominal settings of the simulated belt.
[belt]
speed_cm_s = 50.0
direction = "+x"
[cameras]
fps = 30.0
distance_cm = 90.0
px_per_cm = 4.9
[cameras.anterior]
source = "anterior.mp4"
roi = [0, 150, 640, 330]  # belt band
[cameras.posterior]
source = "/abs/posterior.mp4"
roi = [0, 150, 640, 330]
"""

FAKE_VEGBOT = """\
import json, pathlib, sys, tomllib
args = sys.argv[1:]
assert args[0] == "replay" and "--quiet" in args, args
cfg = tomllib.loads(pathlib.Path(args[args.index("--config") + 1]).read_text())
assert pathlib.Path(cfg["cameras"]["anterior"]["source"]).is_file()
learn = cfg["learn"]
if learn.get("buffer_frames") == 400:
    print("vegbot: out of memory", file=sys.stderr)
    sys.exit(70)
out = []
for line in pathlib.Path(TEMPLATE).read_text().splitlines():
    e = json.loads(line)
    if e["type"] == "prediction" and learn.get("step_every_frames") == 2:
        e["p_remove"] = 0.0  # this run never says "remove"
    out.append(json.dumps(e))
pathlib.Path(args[args.index("--events") + 1]).write_text("\\n".join(out) + "\\n")
"""


def test_toml_writer_round_trips():
    import datetime as dt
    import tomllib

    data = {
        "top": 1,
        "name with space": 'quote " backslash \\ newline \n tab \t é',
        "neg": -2.5e-10,
        "inf": float("inf"),
        "flags": [True, False],
        "when": dt.datetime(2020, 1, 2, 3, 4, 5),
        "day": dt.date(2020, 1, 2),
        "belt": {"speed_cm_s": 50.0, "direction": "+x"},
        "cameras": {"fps": 30.0, "anterior": {"roi": [[0, 1], [2, 3]], "source": "a.mp4"}},
        "only": {"nested": {"deep": {"x": 1}}},
        "empty": {},
        "io": {"lanes": [{"coil": 0, "x": {"y": 1}}, {"coil": 1}], "mode": "dry-run"},
        "inline": [{"a": 1}, 2],
    }
    assert tomllib.loads(dump_toml(data, "a\ncomment")) == data


def test_sweep_config_sets_one_learn_key(tmp_path):
    import tomllib

    clip = tmp_path / "clip"
    clip.mkdir()
    scene = tomllib.loads(SCENE)
    cfg = sweep_config(scene, clip, "buffer_frames", 25)
    assert cfg["learn"] == {"buffer_frames": 25}
    assert cfg["cameras"]["anterior"]["source"] == str((clip / "anterior.mp4").resolve())
    assert cfg["cameras"]["posterior"]["source"] == "/abs/posterior.mp4"
    assert {k: v for k, v in cfg.items() if k != "learn"} | {"cameras": None} == scene | {
        "cameras": None
    }
    assert "learn" not in scene  # the scene itself is untouched
    scene["learn"] = {"buffer_frames": 100, "lr": 1e-4}
    cfg = sweep_config(scene, clip, "step_every_frames", 10)
    assert cfg["learn"] == {"buffer_frames": 100, "lr": 1e-4, "step_every_frames": 10}
    assert absolute_source("/dev/video0", clip) == "/dev/video0"
    assert absolute_source("0", clip) == "0"


def test_sweep_runs_replays_and_tabulates(tmp_path, capsys):
    clip, out = tmp_path / "clip", tmp_path / "out"
    clip.mkdir()
    _, template, _ = write_clip(clip)
    (clip / "scene.toml").write_text(SCENE + "[learn]\nbuffer_frames = 100\nlr = 0.0001\n")
    (clip / "anterior.mp4").write_bytes(b"")
    fake = tmp_path / "fake_vegbot.py"
    fake.write_text(f"TEMPLATE = {str(template)!r}\n" + FAKE_VEGBOT)
    argv = ["sweep", "--clip", str(clip), "--out", str(out), "--buffers", "50,400"]
    argv += ["--strides", "2,5"]
    argv += ["--after-minute", "1", "--vegbot", f"{sys.executable} {fake}"]
    assert vegbot(argv) == 1  # buffer 400 failed, the rest ran
    text = capsys.readouterr().out
    rows = {line.split()[0]: line.split()[1:] for line in text.splitlines() if line[:2] == "  "}
    assert rows["50"][:4] == ["7", "28.57%", "50.00%", "25.00%"]
    assert rows["400"][0] == "failed:" and "out of memory" in " ".join(rows["400"])
    assert rows["2"][:4] == ["7", "57.14%", "0.00%", "0.00%"]  # never removes: right on 4 kept
    assert rows["5"][:2] == ["7", "28.57%"]
    for name in ("buffer", "stride"):
        assert cv2.imread(str(out / f"{name}.png")).shape == (650, 900, 3)
    import tomllib

    cfg = tomllib.loads((out / "stride_2" / "scene.toml").read_text())
    assert cfg["learn"] == {"buffer_frames": 100, "lr": 0.0001, "step_every_frames": 2}
    assert tomllib.loads((out / "buffer_50" / "scene.toml").read_text())["learn"] == {
        "buffer_frames": 50,
        "lr": 0.0001,
    }
    summary = json.loads((out / "sweep.json").read_text())
    strides = {r["value"]: r for r in summary["stride"]["runs"]}
    assert strides[2]["worker"]["accuracy"] == pytest.approx(4 / 7)
    assert summary["buffer"]["key"] == "buffer_frames"
    assert "out of memory" in summary["buffer"]["runs"][1]["error"]
    # Again with --reuse and a vegbot that always fails: only the failed run is tried again.
    argv[argv.index("--vegbot") + 1] = "false"
    assert vegbot([*argv, "--reuse"]) == 1
    text = capsys.readouterr().out
    assert text.count("reusing") == 3 and "buffer_400: replay exited 1" in text


def test_sweep_needs_a_clip(tmp_path, capsys):
    assert vegbot(["sweep", "--clip", str(tmp_path), "--out", str(tmp_path / "o")]) == 78
    err = capsys.readouterr().err.strip()
    assert err == f"vegbot: {tmp_path / 'scene.toml'}: no scene config in the clip folder"
    assert not (tmp_path / "o").exists()
    (tmp_path / "scene.toml").write_text(SCENE)
    assert vegbot(["sweep", "--clip", str(tmp_path), "--out", str(tmp_path / "o")]) == 65
    err = capsys.readouterr().err.strip()
    assert err == f"vegbot: {tmp_path / 'truth.json'}: no ground truth in the clip folder"
