"""Reliability bins and ECE of p_remove: exact on a small case, near 0 when calibrated, large
when overconfident; the diagram is a real PNG."""

import numpy as np
import pytest

from daemon.evaluate.calibration import reliability, write_reliability


def test_ece_by_hand():
    # Bin 0.0-0.1: p 0.05, 0.05, none removed: gap 0.05. Bin 0.9-1.0: p 0.95, 1.0, one removed
    # of two: mean 0.975, share 0.5, gap 0.475. ECE = (2 * 0.05 + 2 * 0.475) / 4.
    r = reliability([0.05, 0.05, 0.95, 1.0], [False, False, True, False])
    assert r.count[0] == 2 and r.count[9] == 2 and r.count[1:9].sum() == 0
    assert r.ece == pytest.approx((2 * 0.05 + 2 * 0.475) / 4)


def test_calibrated_scores_have_small_ece_and_overconfident_ones_large():
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 1, 20000)
    y = rng.uniform(0, 1, p.size) < p
    assert reliability(p, y).ece < 0.015
    sharp = np.where(p > 0.5, 0.99, 0.01)  # right side, far too sure
    assert reliability(sharp, y).ece > 0.2


def test_the_diagram_is_written(tmp_path):
    r = reliability([0.1, 0.4, 0.8], [False, True, True])
    out = tmp_path / "rel.png"
    write_reliability({"task": r}, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_floor_is_what_a_calibrated_p_shows_on_so_few_objects():
    """On 369 objects spread like the subtle task's (many near 0, the rest anywhere), a
    calibrated p's own ECE is about 0.03-0.04, and the floor says so; it shrinks as objects
    grow, and is 0 where p is 0 or 1 (nothing left to chance)."""
    rng = np.random.default_rng(1)
    p = np.concatenate([rng.uniform(0, 0.1, 160), rng.uniform(0, 1, 209)])
    seen = [reliability(p, rng.uniform(0, 1, p.size) < p).ece for _ in range(200)]
    r = reliability(p, rng.uniform(0, 1, p.size) < p)
    assert r.floor == pytest.approx(np.mean(seen), rel=0.1)
    assert 0.025 < r.floor < 0.06 and r.floor < r.floor_p90
    big = np.tile(p, 30)
    assert reliability(big, rng.uniform(0, 1, big.size) < big).floor < r.floor / 4
    assert reliability([0.0, 1.0, 1.0], [False, True, True]).floor == 0.0
