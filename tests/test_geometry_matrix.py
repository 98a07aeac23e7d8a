"""Labels on any belt geometry: each direction, 15-60 fps, 5-15 px/cm, cameras 60-150 cm apart,
dark and light belts. Each case is a few seconds of simulated belt, rendered, replayed and
scored: every object gets a label, and >= 99.5 % of them are right (with 6-20 objects a case:
every one). Labels on tracks that are no object (false detections: belt marks, shadows)
are the detector's to remove and are counted apart, not here.

The case the issue reported (right to left, 25 fps, 7 px/cm, 120 cm, a light belt narrower than
half the image, no region of interest) runs always; the rest is marked slow (`--runslow`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from daemon.config import load_config
from daemon.evaluate.score import LabelScore, score
from daemon.evaluate.truth import load_truth
from daemon.events import read_events
from daemon.runtime.replay import run_replay
from daemon.sim.scenario import SimOptions, simulate

LIGHT = (200.0, 205.0, 210.0)  # BGR: a light grey belt
DARK = (55.0, 55.0, 60.0)

# (direction, fps, px_per_cm, distance_cm, belt colour or None for the style's own[, frame size])
REPORTED = ("-x", 25.0, 7.0, 120.0, LIGHT)
REPORTED_FRAME = (576, 432)  # our simulator keeps the worker out of 640 px views 120 cm apart
MATRIX = [
    ("+x", 30.0, 12.0, 90.0, None),
    ("+y", 15.0, 5.0, 150.0, None),
    ("-y", 60.0, 15.0, 65.0, LIGHT),
    ("+x", 60.0, 10.0, 100.0, DARK),
    ("-x", 15.0, 15.0, 60.0, DARK, (416, 320)),  # views short enough for cameras 60 cm apart
    ("+y", 25.0, 8.0, 120.0, LIGHT),
    ("-y", 30.0, 5.0, 150.0, DARK),
    ("-x", 30.0, 12.0, 90.0, LIGHT),
]
SECONDS = 15.0


def _labels(tmp: Path, case: tuple, seed: int, frame=(640, 480), roi=True) -> LabelScore:
    direction, fps, ppc, dist, colour = case[:5]
    frame = case[5] if len(case) > 5 else frame
    opts = SimOptions(minutes=SECONDS / 60, seed=seed, task=1, worker_error=0.0, fps=fps,
                      direction=direction, px_per_cm=ppc, distance_cm=dist, belt_colour=colour,
                      width=frame[0], height=frame[1], truth_edges=True)
    simulate(tmp, opts)
    scene = tmp / "scene.toml"
    lines = [s for s in scene.read_text().splitlines() if roi or not s.startswith("roi")]
    scene.write_text("\n".join(lines) + "\n[learn]\nenabled = false\n")
    run_replay(load_config(scene), tmp / "events.jsonl", progress=False)
    return score(load_truth(tmp / "truth.json"), read_events(tmp / "events.jsonl")).labels


def _assert_labels_hold(s: LabelScore) -> None:
    assert s.judged >= 6 and s.unlabelled == 0, s
    assert s.correct / s.judged >= 0.995, s


def test_labels_hold_on_the_reported_right_to_left_light_belt(tmp_path):
    _assert_labels_hold(_labels(tmp_path, REPORTED, seed=3, frame=REPORTED_FRAME, roi=False))


@pytest.mark.slow
@pytest.mark.parametrize("case", MATRIX, ids=lambda c: f"{c[0]}-{c[1]:g}fps-{c[2]:g}ppc-{c[3]:g}cm")
def test_labels_hold_on_every_belt_geometry(tmp_path, case):
    _assert_labels_hold(_labels(tmp_path, case, seed=4))


@pytest.mark.slow
def test_one_track_and_a_label_per_object_on_a_slow_belt_at_90_fps(tmp_path):
    """Large uniform parts on a belt at 7 cm/s seen at 90 fps (the real footage the issue
    described): under a pixel a frame, so a one-frame speed sample is mostly the centre's pixel
    steps. Before samples spanned several frames the odometer ran down to a stop and none of
    the objects of this clip got a label."""
    opts = SimOptions(minutes=1.0, seed=4, task=11, worker_error=0.0, fps=90.0,
                      style="slow-large", speed_cm_s=7.0, width=320, height=240, px_per_cm=8.0,
                      distance_cm=60.0, truth_edges=True)
    simulate(tmp_path, opts)
    scene = tmp_path / "scene.toml"
    scene.write_text(scene.read_text() + "\n[learn]\nenabled = false\n")
    run_replay(load_config(scene), tmp_path / "events.jsonl", progress=False)
    s = score(load_truth(tmp_path / "truth.json"), read_events(tmp_path / "events.jsonl"))
    assert s.labels.judged >= 4 and s.labels.correct == s.labels.judged, s.labels
    assert s.one_track.exactly_one == s.one_track.objects and s.one_track.stray == 0, s.one_track
