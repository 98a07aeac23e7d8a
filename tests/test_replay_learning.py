"""Replay with the learner on: predictions before labels, learning that shows, resume."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from daemon.config import load_config
from daemon.evaluate.prequential import judge_recorded
from daemon.events import read_events
from daemon.runtime.replay import run_replay


def test_every_object_is_predicted_before_its_label(replayed_minute):
    events_path, summary = replayed_minute
    events = read_events(events_path)
    predicted: dict[int, int] = {}  # track -> position of its prediction in the stream
    labels = 0
    for i, e in enumerate(events):
        if e["type"] == "prediction":
            assert set(e) >= {"track", "p_remove", "model", "frame", "t"}
            assert 0.0 <= e["p_remove"] <= 1.0
            predicted.setdefault(e["track"], i)
        elif e["type"] == "label":
            labels += 1
            if e["track"] in predicted:
                assert predicted[e["track"]] < i
    with_prediction = sum(1 for e in events if e["type"] == "label" and e["track"] in predicted)
    assert with_prediction >= 0.95 * labels
    assert summary.learning.steps > 100 and summary.learning.models >= 3


def test_models_only_get_newer_and_the_learner_learns(replayed_minute):
    events_path, _ = replayed_minute
    events = read_events(events_path)
    versions = [e["model"] for e in events if e["type"] == "prediction"]
    assert versions == sorted(versions) and versions[-1] >= 3
    # Prequential, against the worker's labels, over the second half of the minute.
    counter = judge_recorded(events, after_s=30.0, threshold=0.5)
    s = counter.score
    assert s.judged >= 25 and s.actually_removed >= 3
    assert s.accuracy >= 0.9 and s.accuracy > s.never_remove, vars(s)


def test_resume_serves_the_last_model_from_the_first_object(sim_minute, learned_minute, tmp_path):
    cfg = load_config(sim_minute / "scene.toml")
    state = tmp_path / "state"
    shutil.copytree(learned_minute.state, state)
    current = json.loads((state / "models" / "current.json").read_text())
    assert (state / "checkpoint.pt").exists()
    second = run_replay(
        cfg, tmp_path / "b.jsonl", progress=False, state_dir=state, resume=True
    )
    preds = [e for e in read_events(tmp_path / "b.jsonl") if e["type"] == "prediction"]
    assert preds[0]["model"] == current["version"]
    assert second.learning.steps == 2 * learned_minute.summary.learning.steps
    assert json.loads((state / "models" / "current.json").read_text())["version"] > current[
        "version"
    ]


def test_learning_can_be_switched_off(sim_minute, tmp_path: Path):
    text = (sim_minute / "scene.toml").read_text() + "\n[learn]\nenabled = false\n"
    (sim_minute / "off.toml").write_text(text)
    try:
        summary = run_replay(load_config(sim_minute / "off.toml"), tmp_path / "e.jsonl",
                             progress=False)
    finally:
        (sim_minute / "off.toml").unlink()
    kinds = {e["type"] for e in read_events(tmp_path / "e.jsonl")}
    assert kinds == {"detection", "label"} and summary.learning is None
