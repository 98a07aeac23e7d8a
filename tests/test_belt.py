import pytest

from daemon.vision.belt import BeltFrame, BeltMotion


def test_odometer_integrates_the_speed_in_force():
    belt = BeltMotion(50.0)
    for i in range(31):
        belt.advance(i / 30, [50.0])
    assert belt.odometer(1.0) == pytest.approx(50.0)
    assert belt.travel(0.5, 1.0) == pytest.approx(25.0)
    # Beyond the last tick the current speed extrapolates.
    assert belt.odometer(1.5) == pytest.approx(75.0)


def test_speed_follows_a_stop_within_a_few_frames_and_ignores_one_outlier():
    belt = BeltMotion(50.0)
    t = 0.0
    for _ in range(10):
        belt.advance(t, [50.0, 49.0, 51.0])
        t += 1 / 30
    belt.advance(t, [300.0])  # a jostled object
    assert belt.speed_cm_s == pytest.approx(50.0)
    for _ in range(5):
        t += 1 / 30
        belt.advance(t, [0.0, 0.2])
    assert belt.speed_cm_s < 1.0


def test_confirmed_odometer_stops_where_measurements_stop():
    belt = BeltMotion(50.0)
    belt.advance(0.0, [50.0])
    belt.advance(1.0, [50.0])
    belt.advance(2.0, [])  # nothing on the belt: the belt may have stopped unseen
    assert belt.odometer(2.0) == pytest.approx(100.0)
    assert belt.confirmed_odometer() == pytest.approx(50.0)


@pytest.mark.parametrize(
    "direction, downstream",
    [("+x", (600, 240)), ("-x", (40, 240)), ("+y", (320, 460)), ("-y", (320, 20))],
)
def test_belt_frame_axes(direction, downstream):
    g = BeltFrame(direction, 10.0, 640, 480)
    assert g.along_cm(*downstream) > 0
    assert g.along_cm(320, 240) == 0
    dx, dy = g.shift_px(2.0)
    assert g.along_cm(320 + dx, 240 + dy) == pytest.approx(2.0)
