"""The offline study re-runs the learner on a replay's recording: with the recorded settings it
says exactly what the replay said; with others it trains and scores like any learner."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from daemon.cli import main
from daemon.errors import ConfigError, DataError
from daemon.events import read_events
from daemon.learn.recording import LABEL, PREDICT, TICK, load_recording
from daemon.learn.study import learn_config, run_study


@pytest.fixture(scope="module")
def recorded(learned_minute) -> tuple[Path, Path]:
    return learned_minute.events, learned_minute.recording


def _predictions(events: list[dict]) -> list[tuple]:
    return [(e["track"], e["frame"], e["t"], e["p_remove"], e["model"])
            for e in events if e["type"] == "prediction"]


def test_the_recording_holds_every_call_in_order(recorded):
    events_path, rec_path = recorded
    rec = load_recording(rec_path)
    kinds = rec.ops[:, 0]
    assert (kinds == TICK).sum() == 1800  # one a frame of the anterior minute
    labels = [e for e in read_events(events_path) if e["type"] == "label"]
    assert (kinds == LABEL).sum() == len(labels)
    assert list(rec.ops[kinds == LABEL, 3]) == [int(e["removed"]) for e in labels]
    assert (kinds == PREDICT).sum() >= len(_predictions(read_events(events_path)))
    assert rec.crops.shape[1:] == (64, 64, 3) and rec.crops.dtype == np.uint8


def test_recorded_settings_give_the_replays_own_predictions(recorded):
    events_path, rec_path = recorded
    rec = load_recording(rec_path)
    result = run_study(rec, learn_config(rec.meta["learn"], []))
    replayed = _predictions(read_events(events_path))
    assert len(replayed) > 40 and max(p[4] for p in replayed) >= 3
    assert _predictions(result.predictions) == replayed


def test_another_setting_changes_what_is_learned(recorded):
    _, rec_path = recorded
    rec = load_recording(rec_path)
    base = run_study(rec, learn_config(rec.meta["learn"], []))
    other = run_study(rec, learn_config(rec.meta["learn"], ["lr=1e-3", "calibrate=false"]))
    assert other.steps == base.steps
    assert [p["model"] for p in other.predictions] == [p["model"] for p in base.predictions]
    assert [p["p_remove"] for p in other.predictions] != [p["p_remove"] for p in base.predictions]


def test_study_command_scores_against_truth_and_prints_ece(recorded, sim_minute, capsys):
    events_path, rec_path = recorded
    rc = main(["study", "--labels", str(rec_path), "--events", str(events_path),
               "--truth", str(sim_minute / "truth.json"), "--after-minute", "0.5"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "study: as recorded" in out and "task" in out and "ECE" in out


def test_bad_settings_and_files_are_one_line_errors(recorded, tmp_path):
    _, rec_path = recorded
    rec = load_recording(rec_path)
    with pytest.raises(ConfigError, match="lr"):
        learn_config(rec.meta["learn"], ["lr=-1"])
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        learn_config(rec.meta["learn"], ["lr"])
    with pytest.raises(ConfigError, match="input_size"):
        run_study(rec, learn_config(rec.meta["learn"], ["input_size=96"]))
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not numpy")
    with pytest.raises(DataError, match="bad.npz"):
        load_recording(bad)


def test_score_prints_ece_and_draws_the_reliability_diagram(recorded, sim_minute, tmp_path,
                                                             capsys):
    events_path, _ = recorded
    png = tmp_path / "rel.png"
    rc = main(["score", "--truth", str(sim_minute / "truth.json"), "--events", str(events_path),
               "--after-minute", "0.5", "--reliability", str(png)])
    out = capsys.readouterr().out
    assert rc == 0 and "against the task: ECE" in out and "against the worker: ECE" in out
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_study_predictions_are_judged_where_they_fall_in_time() -> None:
    from daemon.events import judge_stream
    from daemon.learn.study import with_predictions

    replay = [
        {"type": "prediction", "track": 1, "frame": 60, "t": 2.0, "p_remove": 0.1, "model": 1},
        {"type": "label", "track": 1, "removed": True, "frame": 150, "t": 5.0},
        {"type": "label", "track": 2, "removed": False, "frame": 180, "t": 6.0},
    ]
    study = [
        {"type": "prediction", "track": 1, "frame": 60, "t": 2.0, "p_remove": 0.9, "model": 2},
        {"type": "prediction", "track": 2, "frame": 180, "t": 6.0, "p_remove": 0.2, "model": 2},
    ]
    judged, _ = judge_stream(with_predictions(replay, study))
    # The study's own predictions judge both labels, the one at the label's instant included;
    # the replay's prediction is gone.
    assert judged[1] is not None and judged[1]["p_remove"] == 0.9
    assert judged[2] is not None and judged[2]["p_remove"] == 0.2
