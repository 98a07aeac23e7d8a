"""One honest clock per camera: every event's time is its frame's stamp, never corrected by a
guess, and labels stay right minute after minute with frames lost, light changing, the belt
stopping and objects touching."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from daemon.config import load_config
from daemon.evaluate.score import label_minutes
from daemon.evaluate.truth import load_truth
from daemon.events import read_events
from daemon.runtime.replay import run_replay
from daemon.sim.scenario import SimOptions, simulate


def _replayed(tmp: Path, opts: SimOptions) -> tuple[dict, list[dict], object]:
    simulate(tmp, opts)
    scene = tmp / "scene.toml"
    scene.write_text(scene.read_text() + "[learn]\nenabled = false\n")
    summary = run_replay(load_config(scene), tmp / "events.jsonl", progress=False)
    truth = json.loads((tmp / "truth.json").read_text())
    return truth, read_events(tmp / "events.jsonl"), summary


def _assert_stamped(truth: dict, events: list[dict], fps: float) -> None:
    ticks = truth["frame_ticks"]
    dets = [e for e in events if e["type"] == "detection"]
    assert dets
    for e in dets:
        assert e["t"] == pytest.approx(ticks[e["camera"]][e["frame"]] / fps, abs=1e-4), e


def test_events_carry_the_stamps_of_a_recording_that_lost_frames(tmp_path):
    opts = SimOptions(minutes=20 / 60, seed=8, task=1, worker_error=0.0, dropped_frames=True)
    truth, events, summary = _replayed(tmp_path, opts)
    lost = {c: truth["ticks"] - len(truth["frame_ticks"][c]) for c in ("anterior", "posterior")}
    assert all(lost.values())
    _assert_stamped(truth, events, opts.fps)
    # The summary's gaps are read off the stamps: the lost frames, and nothing else (corrupt
    # frames are in the file, so they are no gap).
    assert summary.gaps == lost
    minutes = label_minutes(load_truth(tmp_path / "truth.json"), events)
    assert sum(m.judged for m in minutes) >= 5
    assert all(m.accuracy == 1.0 for m in minutes if m.judged)


@pytest.mark.slow
def test_labels_stay_flat_minute_after_minute_with_every_hard_case(tmp_path):
    opts = SimOptions(minutes=4.0, seed=9, task=1, lighting=True, speed_changes=True,
                      touching=True, dropped_frames=True)
    truth, events, _ = _replayed(tmp_path, opts)
    _assert_stamped(truth, events, opts.fps)
    minutes = label_minutes(load_truth(tmp_path / "truth.json"), events)
    accuracy = [m.accuracy for m in minutes if m.judged >= 10]
    assert len(accuracy) >= 3 and min(accuracy) >= 0.98, accuracy
