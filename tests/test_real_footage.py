"""Footage we did not make: a phone above a small conveyor, three snack packets crossing it, a
hand placing them, feet below the belt (tests/data/real/README.md: source and MIT licence)."""

import json
from pathlib import Path

import pytest

from daemon.cli.detect import SingleCamera, run_detect
from daemon.config import DetectConfig, TrackConfig, parse_roi

VIDEO = Path(__file__).resolve().parent / "data" / "real" / "delta_conveyor_belt.mp4"


# The splitter on is the daemon's default; off is what a belt of lone items would set. Printed
# packets (many colours, crimped ends) are what a splitter cuts by mistake, so both must hold.
@pytest.mark.parametrize("split_touching", [True, False], ids=["splitter-on", "splitter-off"])
def test_each_packet_is_one_track_and_nothing_off_the_belt_is(tmp_path, split_touching):
    roi = parse_roi([80, 226, 366, 322], "roi")  # the green belt, by eye from one frame
    detect = DetectConfig(split_touching=split_touching)
    cam = SingleCamera(str(VIDEO), 30.0, 5.0, "-x", 50.0, roi, detect, TrackConfig())
    summary = run_detect(cam, None, tmp_path / "ev.jsonl", progress=False)
    assert summary.frames == 387
    assert summary.tracks == 3
    spans: dict[int, list[int]] = {}
    for line in (tmp_path / "ev.jsonl").read_text().splitlines():
        e = json.loads(line)
        spans.setdefault(e["track"], []).append(e["frame"])
    # The packets cross at about frames 40-135, 160-230 and 285-350 (checked by eye, frame by
    # frame); the hand that places them and the feet below the belt make no track.
    windows = [(35, 140), (155, 235), (280, 355)]
    got = sorted((min(f), max(f)) for f in spans.values())
    for (lo, hi), (first, last) in zip(windows, got, strict=True):
        assert lo <= first and last <= hi and last - first > 40
