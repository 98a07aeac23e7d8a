"""The [jets] table: the contract's two keys alone run; every bad key is one line, exit 78."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from daemon.config import WHOLE_BELT, load_config

SCENE = """
[belt]
speed_cm_s = 50.0
[cameras]
fps = 30.0
distance_cm = 90.0
px_per_cm = 4.9
[cameras.anterior]
source = "anterior.mp4"
[cameras.posterior]
source = "posterior.mp4"
"""


def _scene(tmp_path: Path, jets: str) -> Path:
    p = tmp_path / "scene.toml"
    p.write_text(SCENE + "\n[jets]\n" + jets + "\n")
    return p


def test_contract_keys_alone_give_one_lane_across_the_belt(tmp_path: Path) -> None:
    cfg = load_config(_scene(tmp_path, 'mode = "assist"\ndistance_cm = 45.0'))
    assert cfg.jets.mode == "assist" and cfg.jets.distance_cm == 45.0
    assert cfg.jets.lanes == WHOLE_BELT
    assert WHOLE_BELT[0].io_lane == 0 and WHOLE_BELT[0].from_cm == -math.inf


def test_no_jets_table_is_observe(tmp_path: Path) -> None:
    p = tmp_path / "scene.toml"
    p.write_text(SCENE)
    assert load_config(p).jets.mode == "observe"


def test_lanes_are_sorted_spans_on_io_lanes(tmp_path: Path) -> None:
    cfg = load_config(_scene(tmp_path, 'mode = "active"\ndistance_cm = 45.0\n'
                                       "[[jets.lanes]]\nfrom_cm = 0\nto_cm = 5\nio_lane = 1\n"
                                       "[[jets.lanes]]\nfrom_cm = -5\nto_cm = 0\nio_lane = 0\n"))
    assert [(ln.from_cm, ln.io_lane) for ln in cfg.jets.lanes] == [(-5.0, 0), (0.0, 1)]


@pytest.mark.parametrize(
    ("jets", "needle"),
    [
        ('mode = "fire"', 'jets.mode: "fire" (a string) is not one of'),
        ('mode = "assist"', "jets.distance_cm: required key is missing"),
        ('mode = "assist"\ndistance_cm = 120.0', "jets.distance_cm: 120 is out of range (0..90]"),
        ('mode = "assist"\ndistance_cm = 40\ndistnce_cm = 4', "jets.distnce_cm: unknown key"),
        ('distance_cm = 40\naudit_fraction = 1.5', "jets.audit_fraction"),
        ('distance_cm = 40\npulse_min_ms = 80', "jets.pulse_min_ms: 80 is above pulse_max_ms"),
        ('distance_cm = 40\npulse_max_ms = 900', "jets.pulse_max_ms: 900 is out of range"),
        ("distance_cm = 40\n[[jets.lanes]]\nfrom_cm = 0\nto_cm = 5\nio_lane = 7",
         "jets.lanes[0].io_lane: 7 is out of range 0..3"),
        ("distance_cm = 40\n[[jets.lanes]]\nfrom_cm = 5\nto_cm = 0\nio_lane = 0",
         "jets.lanes[0].to_cm: 0 must be above from_cm 5"),
        ("distance_cm = 40\n[[jets.lanes]]\nfrom_cm = 0\nto_cm = 5\nio_lane = 0\n"
         "[[jets.lanes]]\nfrom_cm = 4\nto_cm = 9\nio_lane = 1", "overlap"),
        ("distance_cm = 40\n[[jets.lanes]]\nfrom_cm = 0\nto_cm = 5\nlane = 0",
         "jets.lanes[0].io_lane: required key is missing"),
    ],
)
def test_bad_jets_keys_exit_78_naming_the_key(tmp_path: Path, jets: str, needle: str) -> None:
    r = subprocess.run([sys.executable, "-m", "daemon", "check-config",
                        str(_scene(tmp_path, jets))], capture_output=True, text=True, timeout=60)
    assert r.returncode == 78, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
