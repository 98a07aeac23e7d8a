import random

import numpy as np
import pytest

from daemon.vision.belt import BeltFrame, BeltMotion

FPS = 30.0


def _drive(belt: BeltMotion, speeds: list[float], samples_of, t0: float = 0.0) -> list[float]:
    """Advance tick by tick, belt moving at speeds[k] over the frame ending at tick k; returns
    the true travel at each tick (samples_of(k, v) gives that tick's velocity samples)."""
    travel, true = 0.0, []
    for k, v in enumerate(speeds):
        if k:
            travel += v / FPS
        belt.advance(t0 + k / FPS, samples_of(k, v))
        true.append(travel)
    return true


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


def test_a_speed_change_shows_in_the_odometer_within_the_tick_it_happens():
    belt = BeltMotion(50.0)
    speeds = [50.0] * 30 + [20.0] * 10
    true = _drive(belt, speeds, lambda k, v: [v, v, v])
    for k in range(30, 40):
        assert belt.odometer(k / FPS) == pytest.approx(true[k], abs=1e-9)
    assert belt.speed_cm_s == pytest.approx(20.0, abs=1e-6)


def test_a_lone_object_shows_a_stop_one_tick_late_and_the_odometer_is_mended():
    belt = BeltMotion(50.0)
    speeds = [50.0] * 30 + [0.0] * 10
    true = _drive(belt, speeds, lambda k, v: [v])
    assert belt.odometer(30 / FPS) == pytest.approx(true[30])  # the held tick, integrated at 0
    assert belt.odometer(39 / FPS) == pytest.approx(true[39])
    assert belt.speed_cm_s == pytest.approx(0.0, abs=1e-6)


def test_one_jostled_object_or_a_merged_pair_does_not_move_the_odometer():
    belt = BeltMotion(50.0)
    jolts = {20: [50.0, 50.0, 140.0],  # one object pushed by a hand
             25: [90.0, 90.0, 50.0],  # two tracks of a touching pair jump as their blobs merge
             30: [160.0]}  # the only object on the belt, jostled once

    def samples(k: int, v: float) -> list[float]:
        return jolts.get(k, [v, v] if k > 28 else [v, v, v])

    true = _drive(belt, [50.0] * 40, samples)
    assert belt.odometer(39 / FPS) == pytest.approx(true[39], abs=1e-9)
    assert belt.rejected == 1 + 2 + 1


def test_speed_and_arrival_follow_a_ramp_without_lag():
    belt = BeltMotion(50.0)
    # 50 cm/s, then slowing at 100 cm/s^2 (a stop in 0.5 s)
    speeds = [50.0] * 30 + [max(50.0 - 100.0 * (k + 0.5) / FPS, 0.0) for k in range(8)]
    true = _drive(belt, speeds, lambda k, v: [v, v, v])
    now = 37 / FPS
    v_now = 50.0 - 100.0 * 8 / FPS  # at the tick, not the middle of its frame
    assert belt.speed_cm_s == pytest.approx(v_now, abs=0.05)
    assert belt.accel_cm_s2 == pytest.approx(-100.0, rel=0.01)
    # The arrival 1.5 cm ahead on the ramp: v t - 50 t^2 = 1.5
    ahead = true[-1] + 1.5
    t_true = (v_now - np.sqrt(v_now**2 - 4 * 50.0 * 1.5)) / (2 * 50.0)
    assert belt.time_at(ahead, now, 1.0) == pytest.approx(now + t_true, abs=5e-4)


def test_position_noise_does_not_accumulate_in_the_odometer():
    rng = np.random.default_rng(0)
    belt = BeltMotion(50.0)
    sigma = 0.05  # cm, a tracked centre's jitter
    noise = rng.normal(0.0, sigma, (600, 3))
    # each sample is the difference of two noisy positions of the same three objects
    true = _drive(belt, [50.0] * 600,
                  lambda k, v: [v + (noise[k, i] - noise[k - 1, i]) * FPS for i in range(3)]
                  if k else [v] * 3)
    err = [belt.odometer(k / FPS) - true[k] for k in range(600)]
    assert max(abs(e) for e in err) < 4 * sigma  # a random walk would reach ~ sigma * sqrt(600)


def test_one_object_on_a_slow_belt_at_a_high_frame_rate_keeps_the_speed():
    """7 cm/s at 90 fps and 8 px/cm is 0.6 px a frame: one object's velocity samples scatter by
    half the speed. Only slowdowns are confirmed, so an estimate that never learned this noise
    (no second object to scatter about) ratcheted down towards zero."""
    rng = np.random.default_rng(4)
    fps, speed, px_per_cm = 90.0, 7.0, 8.0
    belt = BeltMotion(nominal_cm_s=speed)
    # Each sample: the displacement of a blob centre (0.25 px noise at each end) over a frame.
    noise_cm_s = 0.25 * np.sqrt(2) / px_per_cm * fps
    speeds = []
    for i in range(1, 900):
        belt.advance(i / fps, [speed + float(rng.normal(0.0, noise_cm_s))])
        speeds.append(belt.speed_cm_s)
    # The speed is a fit over 0.3 s of such samples: its median, not its last value. The
    # odometer still falls a few per cent short (measured 88-99 % over seeds 0-4): the lone
    # slowdowns confirmed in the first ticks, before the noise is known. Before the noise was
    # learned from a lone object's innovations it ended at 0.46 cm/s and 20 % of the travel.
    assert float(np.median(speeds[90:])) == pytest.approx(speed, abs=1.0)
    assert 0.85 <= belt.travel(1 / fps, 899 / fps) / (speed * 898 / fps) <= 1.1


def _lone_object(belt: BeltMotion, error_cm: list[float], speed: float = 45.0) -> list[float]:
    """One object tracked at a constant belt speed, its measured position off by error_cm[k] at
    tick k; returns the true travel at each tick."""
    def samples(k: int, v: float) -> list[float]:
        return [v + (error_cm[k] - error_cm[k - 1]) * FPS] if k else [v]

    return _drive(belt, [speed] * len(error_cm), samples)


def test_a_position_off_for_one_frame_telescopes_in_the_odometer():
    """A lone object's edge jumps ahead for a frame and settles a little behind: a sample beyond
    the tolerance (held), then one inside it the other way. Integrating the first as predicted
    while keeping the second put the odometer 0.47 cm behind the object for good; repeated on a
    lone object jittering at the edge of the view it was 13 cm short in 1.8 s on the hard-case
    clip, and the two touching objects that crossed then were called removed."""
    jitter = np.random.default_rng(0).normal(0.0, 0.02, 60)  # a whole blob's centre
    error = list(jitter + np.array([0.0] * 31 + [0.47] + [0.2] * 28))  # +14, then -8 cm/s
    belt = BeltMotion(50.0)
    true = _lone_object(belt, error)
    seen = [t + e for t, e in zip(true, error, strict=True)]  # where the object was measured
    for k in range(32, len(error)):
        moved = belt.travel(30 / FPS, k / FPS)
        assert moved == pytest.approx(seen[k] - seen[30], abs=1e-6)


@pytest.mark.parametrize("sigma_cm", [0.15, 0.3])
def test_one_object_with_a_jittering_edge_keeps_the_belt_travel(sigma_cm):
    """A lone object's position noisy by sigma (a clipped blob's edge: 2-4 px at 12 px/cm), so its
    samples scatter by 6-13 cm/s about 45 cm/s. Seeds 0-9 at 0.15 cm / 0.3 cm once ended at
    18 % (seed 3: a parabola through the first five knots predicted a stop, and since speed-ups
    were never confirmed the prediction never came back) and at 47 % (seed 8) of the travel."""
    for seed in range(10):
        rng = np.random.default_rng(seed)
        belt = BeltMotion(50.0)
        true = _lone_object(belt, list(rng.normal(0.0, sigma_cm, 300)))
        ratio = belt.travel(1 / FPS, 299 / FPS) / (true[299] - true[1])
        assert 0.97 <= ratio <= 1.03, (seed, ratio)


def test_a_steady_belt_extrapolates_by_its_speed_over_a_longer_window():
    # Three objects, each sample 1 cm/s of noise, at 15 fps: the travel predicted 0.2 s ahead
    # (a jet's commit) is what the fit's speed and acceleration make of a few noisy knots.
    # Fit over 0.3 s alone, its error was 0.156 cm rms (3 ms at 50 cm/s), a false
    # acceleration now and then; over the steady second, 0.104 cm.
    errs = []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        belt = BeltMotion(50.0)
        for k in range(15 * 8):
            belt.advance(k / 15, list(50.0 + rng.normal(0.0, 1.0, 3)))
            if k > 30:
                errs.append(belt.odometer(k / 15 + 0.2) - belt.odometer(k / 15) - 10.0)
    assert float(np.sqrt(np.mean(np.square(errs)))) < 0.125


def test_a_ramp_that_begins_leaves_the_steady_window():
    # 50 cm/s for 3 s, then slowing at 20 cm/s^2: within 0.4 s the speed follows the ramp
    # (the long line over the steady second would still say ~48 cm/s).
    speeds = [50.0] * 45 + [50.0 - 20.0 * (k + 0.5) / 15 for k in range(6)]
    belt = BeltMotion(50.0)
    for k, v in enumerate(speeds):
        belt.advance(k / 15, [v, v, v])
    assert belt.speed_cm_s == pytest.approx(50.0 - 20.0 * 6 / 15, abs=0.2)


def test_one_jittering_object_keeps_the_speed_of_the_belt():
    # A lone object at 50 cm/s whose centre jitters by a pixel (6 px/cm, 15 fps): its samples
    # swing by 2.5-5 cm/s, and the short fit followed them. Travel predicted 0.5 s ahead (an
    # object between the views, nothing else in sight) erred 1.5-1.75 cm rms per seed; over
    # the steady second 0.06-0.38 cm.
    errs = []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        jitter = rng.choice([-1.0, 0.0, 1.0], 150) / 6
        belt = BeltMotion(50.0)
        for k in range(150):
            belt.advance(k / 15, [50.0 + (jitter[k] - jitter[k - 1]) * 15] if k else [])
            if k > 30:
                errs.append(belt.odometer(k / 15 + 0.5) - belt.odometer(k / 15) - 25.0)
    assert float(np.sqrt(np.mean(np.square(errs)))) < 0.5


# Recorded on the closed-loop twin (seed 1, 50 cm/s, 15 fps; tools/twin_loop.py): each tick's
# speed samples over 2.6 s, the last two from one object's cut edge as it left the anterior
# view; then nothing was in view of either camera for 0.7 s.
_LEAVING = [[50.0, 50.96], [50.0, 50.0], [50.0], [50.0], [50.0], [50.0, 50.0], [55.0, 50.0],
            [50.0], [50.0, 52.41], [45.0], [52.5], [52.5], [50.0], [50.0, 50.0], [50.0, 45.0],
            [50.0, 55.0], [50.0, 45.0], [49.78, 50.0, 52.5], [50.0, 50.0], [50.0, 50.0],
            [49.97, 50.0], [50.0, 50.71], [50.0, 49.29], [50.0, 50.0], [50.71], [50.0, 50.0],
            [50.0, 49.33], [50.0, 50.0], [50.0, 50.67], [50.0], [50.0], [50.0], [50.0], [50.0],
            [50.0], [50.0], [50.0], [], [48.35], [57.45]]


def test_the_last_sample_before_an_empty_view_does_not_set_the_speed():
    # The short fit's window found no parabola within its usual residual and fell back to the
    # last segment alone: 57.45 cm/s, and the 0.7 s with nothing in view put the odometer
    # 5.2 cm ahead of the belt (the objects between the views 100 ms early at the jet). The
    # belt had run steady over the last second: its line says 50.1 cm/s.
    belt = BeltMotion(50.0)
    for k, samples in enumerate(_LEAVING):
        belt.advance(k / 15, samples)
    now = (len(_LEAVING) - 1) / 15
    assert belt.speed_cm_s == pytest.approx(50.0, abs=0.5)
    assert belt.odometer(now + 0.7) - belt.odometer(now) == pytest.approx(35.0, abs=0.35)


def test_the_steady_line_gives_way_at_the_onset_of_a_stop():
    # 50 cm/s for 4 s, then stopping at 60 cm/s^2; three objects, 1 cm/s of noise a sample. A
    # parabola over the steady second bends out of its noise only from the third tick of the
    # stop on: until then the line lagged. Travel predicted 0.2 s ahead, mean error over 8
    # seeds at the stop's second tick: 1.83 cm by the line, 0.91 by the short fit alone.
    errs = []
    for seed in range(8):
        rng = np.random.default_rng(seed)
        belt = BeltMotion(50.0)
        onset = 60
        for k in range(onset + 3):
            v = 50.0 - 60.0 * max(k - onset - 0.5, 0.0) / 15  # mean speed over the frame
            belt.advance(k / 15, list(v + rng.normal(0.0, 1.0, 3)) if k else [])
        t = (onset + 2) / 15
        true = 50.0 * 0.2 - 60.0 * ((2 / 15 + 0.2) ** 2 - (2 / 15) ** 2) / 2
        errs.append(abs(belt.travel(t, t + 0.2) - true))
    assert float(np.mean(errs)) < 1.2, np.mean(errs)


def test_a_coarse_sample_counts_as_the_prediction_unless_it_shows_a_stop():
    # Exact whole-view samples (the twin's belt moves whole pixels: every sample 50.0), then
    # one tick seen only by a cut blob's edge at 55 cm/s and 0.5 s with nothing in view. At its
    # value it became the speed (no window of exact knots fits one bent knot) and the 0.5 s
    # extrapolated 2.5 cm too far; as the prediction the odometer stays on the belt.
    belt = BeltMotion(50.0)
    for k in range(30):
        belt.advance(k / 15, [50.0, 50.0])
    t = 30 / 15
    assert belt.coarse_sample(t, 55.0) == pytest.approx(50.0)
    assert belt.coarse_sample(t, 5.0) == 5.0  # off by more than the tolerance: a stop, as is
    belt.advance(t, [belt.coarse_sample(t, 55.0)])
    assert belt.coarse_sample(t, 55.0) is None  # this tick already has a sample
    for k in range(31, 39):
        belt.advance(k / 15, [])
    assert belt.odometer(38 / 15) == pytest.approx(50.0 * 38 / 15, abs=0.05)
    assert belt.speed_cm_s == pytest.approx(50.0, abs=0.01)


def test_cut_blob_ticks_leave_the_samples_scatter_alone():
    # Whole views scattering 1 cm/s, then a long stretch seen only by a cut blob: its samples,
    # weighed against the prediction, are no measure of the belt's scatter. Counted as one,
    # each lone one (at or near the prediction) pulled the scatter towards zero, and with it
    # the steady line's give-way and the cut blobs' own weighting.
    rng = random.Random(5)
    belt = BeltMotion(50.0)
    for k in range(60):
        belt.advance(k / 15, [50.0 + rng.gauss(0, 1.0), 50.0 + rng.gauss(0, 1.0)])
    before = None
    for k in range(60, 260):
        t = k / 15
        coarse = belt.coarse_sample(t, 50.0 + rng.gauss(0, 0.3))
        belt.advance(t, [] if coarse is None else [coarse])
        # (a tick's scatter is of the samples before it: the first one here has them all)
        before = belt.scatter_cm_s if before is None else before
    assert before is not None and 0.6 < before < 1.5
    assert belt.scatter_cm_s == pytest.approx(before, rel=0.01)


def test_a_ramp_seen_only_by_cut_blobs_is_followed():
    # Whole views every other tick (positions in whole pixels at 6 px/cm, as the twin's), cut
    # blobs (scatter 4 cm/s more) between them; the belt begins
    # to slow at 10 cm/s^2 at 4 s, seen by whole views until 4.5 s, then by cut blobs alone
    # while it slows to 40 cm/s (at 5 s) and runs on. Counted as the prediction, cut samples
    # kept the speed the whole views last gave (or the fit's deceleration past the ramp's end).
    # Weighed against the prediction by their variances (its own grows with the gap since the
    # last whole view and the acceleration it carries) they pull it onto the belt.
    rng = random.Random(3)

    def travel(t: float) -> float:  # the belt's: 50 cm/s, the ramp, then 40
        r = min(max(t - 4.0, 0.0), 1.0)
        return 50.0 * min(t, 4.0) + 50.0 * r - 5.0 * r * r + 40.0 * max(t - 5.0, 0.0)

    belt = BeltMotion(50.0)
    fps = 15
    t0 = 1 / fps
    for k in range(1, 8 * fps):
        t = k / fps
        v = (round(travel(t) * 6) - round(travel(t - 1 / fps) * 6)) / 6 * fps  # whole pixels
        if t < 4.5 and k % 2 == 0:
            belt.advance(t, [v, v])
        else:
            c = belt.coarse_sample(t, v + rng.gauss(0.0, 4.0))
            belt.advance(t, [c] if c is not None else [])
    t = (8 * fps - 1) / fps
    # (Over seeds 0-19 of the cut blobs' scatter the blend ended 1-6 cm off, at 37-45 cm/s;
    # the prediction alone 15.7 cm off at 45 cm/s in 18 of them.)
    assert belt.odometer(t) - belt.odometer(t0) == pytest.approx(travel(t) - travel(t0), abs=7.0)
    assert belt.speed_cm_s == pytest.approx(40.0, abs=6.0)


def test_a_lone_object_seen_every_other_frame_shows_a_stop():
    # A lone object matched only every other frame as the belt stops: each sample held off the
    # prediction (slower) was followed by a tick with none. A held run lost on such a tick was
    # never confirmed, and the odometer ran on at 50 cm/s over a standing belt.
    belt = BeltMotion(50.0)
    speeds = [50.0] * 30 + [0.0] * 12
    true = _drive(belt, speeds, lambda k, v: [v] if k < 30 or k % 2 == 0 else [])
    assert belt.odometer(40 / FPS) == pytest.approx(true[40], abs=1e-6)
    assert belt.speed_cm_s == pytest.approx(0.0, abs=1e-6)


def test_a_run_confirmed_as_the_belt_is_integrated_at_its_own_samples():
    # 65 cm/s seen by three objects; then the two tracks of a touching pair, alone in view, are
    # slow twice (their blobs cut anew: two ticks off the prediction the same way, slower, are
    # taken for a hard slowdown); then a lone object shows 65 again, faster than the falling
    # prediction: held until off the same way for as long as the speed fit spans, then
    # confirmed. Left as predicted, the held run had lost (65 - 40) x 0.3 s = 7.5 cm for good.
    belt = BeltMotion(50.0)
    pair = {60: [40.0, 40.0], 61: [40.0, 40.0]}

    def samples(k: int, v: float) -> list[float]:
        return pair.get(k, [v, v, v] if k < 60 else [v])

    true = _drive(belt, [65.0] * 90, samples)
    lost = 2 * (65.0 - 40.0) / FPS  # the pair's two ticks, taken for the belt
    assert belt.odometer(89 / FPS) == pytest.approx(true[89] - lost, abs=0.05)
    assert belt.speed_cm_s == pytest.approx(65.0, abs=0.5)


def test_a_stop_seen_first_by_one_object_then_by_all_is_integrated_from_its_onset():
    # The only object whose sample closed the first tick of a stop was held (one is no
    # consensus); in the next tick all three objects show it: the held tick was the stop's
    # onset, and is integrated at its sample, not left as predicted (1.7 cm ahead).
    belt = BeltMotion(50.0)
    speeds = [50.0] * 30 + [0.0] * 10
    true = _drive(belt, speeds, lambda k, v: [v] if k == 30 else [v, v, v])
    assert belt.odometer(39 / FPS) == pytest.approx(true[39], abs=1e-6)


def test_a_run_held_before_an_outage_is_not_confirmed_by_what_comes_after_it():
    # A lone object's sample far slower than the belt is held; then no frame at all for 5 s
    # (a camera outage), and after it a lone object slow twice (the rule for a hard slowdown
    # would confirm the run). The belt did who knows what in the gap: the tick held before it
    # is no onset of the slow belt after it, so it stays as integrated (as predicted) instead
    # of being integrated again at its sample.
    belt = BeltMotion(50.0)
    for k in range(30):
        belt.advance(k / FPS, [50.0] * 3)
    held_t = 30 / FPS
    belt.advance(held_t, [30.0])
    before = belt.odometer(held_t)
    for k in range(5):
        belt.advance(held_t + 5.0 + k / FPS, [30.0])
    assert belt.odometer(held_t) == pytest.approx(before, abs=1e-9)


def _cut_blob_travel_error_after_empty_belt(empty_s: float) -> float:
    """Whole views alternating with cut-blob ticks for 30 s, an empty belt for empty_s, then
    1 s of cut blobs alone running 7 % fast (objects coming into view): the odometer's error."""
    rng = random.Random(1)
    belt, fps, k = BeltMotion(50.0), 15, 1
    while k < 30 * fps:
        t = k / fps
        if k % 3:
            belt.advance(t, [50.0 + rng.gauss(0, 0.5), 50.0 + rng.gauss(0, 0.5)])
        else:
            c = belt.coarse_sample(t, 53.5 + rng.gauss(0, 4.0))
            belt.advance(t, [] if c is None else [c])
        k += 1
    for _ in range(int(empty_s * fps)):
        belt.advance(k / fps, [])
        k += 1
    t0, o0 = k / fps, belt.odometer(k / fps)
    for _ in range(fps):
        c = belt.coarse_sample(k / fps, 53.5 + rng.gauss(0, 4.0))
        belt.advance(k / fps, [] if c is None else [c])
        k += 1
    t = (k - 1) / fps
    return belt.odometer(t) - o0 - 50.0 * (t - t0)


def test_cut_blobs_after_a_long_empty_belt_weigh_no_more_than_after_a_short_one():
    # The prediction's uncertainty was learnt over gaps of a second or so; read linearly over
    # ten minutes of empty belt it made the first cut blobs count almost raw (their 7 % fast
    # bias straight into the odometer).
    short, long = (_cut_blob_travel_error_after_empty_belt(s) for s in (5.0, 600.0))
    assert abs(long - short) < 0.2 and abs(long) < 1.5, (short, long)


def test_whole_views_at_the_same_stamp_replace_a_cut_blobs_sample():
    # A recording gives both cameras one clock: the anterior frame shows only a cut blob (its
    # sample weighed against the prediction), the posterior frame at the same stamp whole
    # views. They, not the cut blob, measure the tick: the same as if the cut blob had come
    # second (and been refused for a tick that already has samples).
    def run(cut_first: bool) -> BeltMotion:
        belt = BeltMotion(50.0)
        for k in range(40):
            belt.advance(k / FPS, [50.0, 50.0])
        for k in range(40, 60):
            t = k / FPS
            if cut_first:
                c = belt.coarse_sample(t, 58.0)
                belt.advance(t, [] if c is None else [c])
                belt.advance(t, [47.0, 47.2])
            else:
                belt.advance(t, [47.0, 47.2])
                assert belt.coarse_sample(t, 58.0) is None
        return belt

    a, b = run(True), run(False)
    assert a.odometer(59 / FPS) == pytest.approx(b.odometer(59 / FPS), abs=1e-9)
    assert a.speed_cm_s == pytest.approx(b.speed_cm_s, abs=1e-9)


def test_the_fast_forms_give_the_exact_forms_results() -> None:
    """The odometer's quick medians and significance tests (speed, not behaviour): the same
    median as statistics.median, the same decisions as pinv and statistics.stdev."""
    import statistics

    from daemon.vision import belt as b

    rng = random.Random(7)
    window = b._Window(25)
    for k in range(200):
        window.append(rng.choice([0.0, 1.0, rng.random(), rng.gauss(0, 3)]))
        kept = list(window._order)
        assert window.median() == statistics.median(kept), k
    for k in range(600):
        n = rng.randint(4, 31)
        tau = np.array(sorted(rng.uniform(-1.0, 0.0) for _ in range(n - 1)) + [0.0])
        if k % 3 == 0:  # knots in near pairs (two cameras stamped microseconds apart), short
            pairs = sorted(rng.uniform(-0.05, 0.0) for _ in range((n + 1) // 2))
            gap = 10.0 ** rng.uniform(-6.0, -3.0)
            tau = np.array(sorted(x + d for x in pairs for d in (0.0, gap))[:n])
            tau = tau - tau[-1]
        quad = np.vander(tau, 3)
        var, a = rng.uniform(1e-6, 1.0), rng.uniform(-5.0, 5.0)
        limit = 2.0 * 2.0 * float(np.sqrt(max(float(var * np.linalg.pinv(quad.T @ quad)[0, 0]),
                                                 0.0)))
        for acc in (a, limit, limit * (1 + 1e-12), limit * (1 - 1e-12)):
            exact = abs(acc) > limit
            assert b._bent(acc, var, tau, quad) == exact
        xs = [rng.gauss(0, 1) for _ in range(n)]
        sd = statistics.stdev(xs)
        for d in (rng.gauss(0, 3), 2.0 * sd, 2.0 * sd * (1 + 1e-12), -2.0 * sd):
            assert b._out_of_scatter(d, xs) == (abs(d) > 2.0 * sd)
