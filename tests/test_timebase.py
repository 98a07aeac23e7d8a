"""The named time bases and their one converter (daemon/timebase.py)."""

from __future__ import annotations

import numpy as np
import pytest

from daemon.sources.source import Frame
from daemon.timebase import Clocks, rebase
from daemon.vision.belt import BeltMotion

IMAGE = np.zeros((2, 2, 3), np.uint8)


def _belt(speeds: list[tuple[float, float]], fps: float = 30.0) -> BeltMotion:
    """A belt driven tick by tick: each (duration_s, cm/s) segment measured at every tick."""
    belt = BeltMotion(speeds[0][1])
    t = 0.0
    belt.advance(t, [speeds[0][1]] * 3)
    for dur, v in speeds:
        for _ in range(round(dur * fps)):
            t += 1 / fps
            belt.advance(t, [v] * 3)
    return belt


def test_rebase_makes_a_new_frame_and_leaves_the_old_one() -> None:
    f = Frame(4, 0.5, IMAGE)
    g = rebase(f, origin=100.25, base=100.0)
    assert g.t == pytest.approx(0.75) and g.index == 4 and g.image is IMAGE
    assert f.t == 0.5  # the source's frame is never changed in place
    assert rebase(f, None, 100.0) is f  # an index-stamped source is already on the run base


def test_io_clock_is_the_run_clock_offset_by_its_monotonic_origin() -> None:
    c = Clocks(30.0, BeltMotion(50.0), io_base=5000.0)
    assert c.io_s(2.5) == 5002.5
    assert c.run_from_io(c.io_s(2.5)) == pytest.approx(2.5)
    replay = Clocks(30.0, BeltMotion(50.0))
    with pytest.raises(ValueError, match="no I/O clock"):
        replay.io_s(1.0)


def test_belt_travel_and_its_inverse_round_trip_across_a_speed_change() -> None:
    belt = _belt([(2.0, 50.0), (2.0, 20.0)])
    c = Clocks(30.0, belt)
    now = 4.0
    # the odometer integrates each tick's measured travel: the change shows at once
    assert c.belt_cm(now) == pytest.approx(50 * 2 + 20 * 2, abs=1e-6)
    for t in (0.5, 1.9, 2.7, 3.9):
        cm = c.belt_cm(t)
        assert c.run_at_belt(cm, now, 3.0) == pytest.approx(t, abs=1e-6)


def test_future_arrival_follows_the_current_speed_estimate() -> None:
    belt = _belt([(1.0, 50.0)])
    c = Clocks(30.0, belt)
    now = 1.0
    ahead = c.belt_cm(now) + 25.0
    assert c.run_at_belt(ahead, now, 3.0) == pytest.approx(now + 0.5)
    slow = _belt([(1.0, 50.0), (1.0, 10.0)])
    c2 = Clocks(30.0, slow)
    assert c2.run_at_belt(c2.belt_cm(2.0) + 25.0, 2.0, 3.0) == pytest.approx(2.0 + 2.5)


def test_no_arrival_is_predicted_while_the_belt_stands() -> None:
    belt = _belt([(1.0, 50.0), (1.0, 0.0)])
    c = Clocks(30.0, belt)
    assert c.run_at_belt(c.belt_cm(2.0) + 1.0, 2.0, 3.0) is None
    # a point already passed still has its (past) time
    assert c.run_at_belt(c.belt_cm(0.5), 2.0, 3.0) == pytest.approx(0.5, abs=1e-6)
