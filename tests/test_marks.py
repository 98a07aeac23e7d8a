import json
from pathlib import Path

import numpy as np
import pytest

from daemon.vision.belt import BeltFrame, BeltMotion
from daemon.vision.marks import BeltMarks, MarkFilter, Signature
from daemon.vision.track import TrackSummary, TrackUpdate

LOOP = 720.0
VIEW = 53.3
PAINT = ((0.2, 0.2, 0.6), (0.6, 0.3, 0.1), (1 / 3, 1 / 3, 1 / 3))


def _marks(rng: np.random.Generator, n: int) -> list[Signature]:
    return [
        Signature(float(rng.uniform(0, LOOP)), float(rng.uniform(-14, 14)),
                  float(rng.uniform(1.5, 6)), float(rng.uniform(1, 6)), PAINT[i % 3])
        for i in range(n)
    ]


def _produce(rng: np.random.Generator, s: float) -> Signature:
    # Few kinds, alike in size and colour: the hardest case for chance matches.
    c = (0.2, 0.35, 0.45)
    return Signature(s, float(rng.uniform(-12, 12)), float(rng.uniform(3.5, 4.5)),
                     float(rng.uniform(1.0, 1.3)), c)


def _jitter(rng: np.random.Generator, sig: Signature, shift: float) -> Signature:
    return Signature(sig.belt_cm + shift + float(rng.normal(0, 1.0)),
                     sig.across_cm + float(rng.normal(0, 0.2)),
                     sig.radius_cm * float(rng.uniform(0.95, 1.05)), sig.elongation,
                     sig.chroma)


def test_marks_that_come_round_again_are_found_and_produce_is_not():
    rng = np.random.default_rng(1)
    belt = BeltMarks(VIEW)
    marks = _marks(rng, 12)
    called = {"mark": 0, "produce": 0}
    for loop in range(4):
        passing = [(_jitter(rng, m, loop * LOOP), "mark") for m in marks]
        passing += [(_produce(rng, float(rng.uniform(0, LOOP)) + loop * LOOP), "produce")
                    for _ in range(17)]
        for sig, what in sorted(passing, key=lambda p: p[0].belt_cm):
            if belt.is_mark(sig):
                called[what] += 1
            belt.add(sig)
    assert belt.loop_cm is not None and abs(belt.loop_cm - LOOP) < 3.0
    assert called["produce"] == 0
    assert called["mark"] >= 2 * len(marks)  # the third and fourth passes at least
    # The same place on the belt, but something else there (other colour): not the mark.
    other = Signature(marks[0].belt_cm + 4 * LOOP, marks[0].across_cm, marks[0].radius_cm,
                      marks[0].elongation, (0.1, 0.6, 0.3))
    assert not belt.is_mark(other)


def test_produce_alike_to_what_lay_there_one_loop_earlier_is_not_a_mark():
    """Once two loops are remembered, a mark must have been there on both: an apple that
    happens to lie where a look-alike apple lay one loop ago (common on a belt of one kind)
    is still an object."""
    rng = np.random.default_rng(3)
    belt = BeltMarks(VIEW)
    marks = _marks(rng, 12)
    for loop in range(3):
        for sig in sorted((_jitter(rng, m, loop * LOOP) for m in marks),
                          key=lambda sig: sig.belt_cm):
            belt.add(sig)
    assert belt.loop_cm is not None
    apple = _produce(rng, 3 * LOOP + 100.0)
    belt.add(apple)
    twin = _jitter(rng, apple, LOOP)  # alike, one loop on: chance, not the belt
    assert not belt.is_mark(twin)
    assert belt.is_mark(_jitter(rng, marks[0], 3 * LOOP))  # a mark is there every loop


def test_an_unmarked_belt_never_finds_a_loop():
    # Two hours of one kind of produce, a fruit every 42 cm on average.
    rng = np.random.default_rng(2)
    belt = BeltMarks(VIEW)
    s = 0.0
    for _ in range(6000):
        s += float(rng.exponential(42.0))
        sig = _produce(rng, s)
        assert not belt.is_mark(sig)
        belt.add(sig)
    assert belt.loop_cm is None


def _summary(tid: int, mark_cm: float, chroma: tuple[float, float, float]) -> TrackSummary:
    return TrackSummary(id=tid, camera="anterior", first_frame=0, last_frame=1, first_t=0.0,
                        last_t=0.0, mark_cm=mark_cm, across_cm=0.0, radius_cm=3.0,
                        colour=(0.0, 0.0, 0.0), hits=10, crops=(), chroma=chroma,
                        elongation=1.0)


def test_the_filter_holds_back_a_marks_detections_and_its_track():
    belt = BeltMotion(50.0)
    belt.advance(0.0, [])
    geom = BeltFrame("+x", 12.0, 640, 480)
    f = MarkFilter(geom, belt)
    paint = (0.6, 0.2, 0.2)
    tid = 0
    for loop in range(3):  # one dot of paint each loop, and its votes
        for k in range(6):
            tid += 1
            f.marks.add(Signature(loop * LOOP + 100.0 * k, 2.0 * k, 3.0, 1.0, paint))
    assert f.marks.loop_cm is not None

    from daemon.vision.detect import Blob

    dot = Blob(320.0, 240.0, 50.0, 50.0, 0.0, 1900.0, False, colour=(153.0, 51.0, 51.0))
    event = {"type": "detection", "camera": "anterior", "frame": 1, "t": 0.0, "cx": 320.0,
             "cy": 240.0, "w": 50.0, "h": 50.0, "angle": 0.0, "track": 99}
    # The dot at belt position 3 loops on (odometer 0 at t 0: the view centre is belt 0).
    f.marks._seen.append(Signature(-LOOP, 0.0, 0.5 * np.hypot(50, 50) / 12, 1.0, paint))
    update = TrackUpdate(detections=[event], blob_tracks=[99])  # type: ignore[list-item]
    assert f.detections(update, [dot]) == []
    assert f.finished(_summary(99, 0.0, paint))
    # A fruit at another place is kept, detections and track.
    fruit = Blob(100.0, 240.0, 50.0, 50.0, 0.0, 1900.0, False, colour=(60.0, 100.0, 150.0))
    event2 = dict(event, track=100, cx=100.0)
    update = TrackUpdate(detections=[event2], blob_tracks=[100])  # type: ignore[list-item]
    assert f.detections(update, [fruit]) == [event2]
    assert not f.finished(_summary(100, 18.3, (0.19, 0.32, 0.49)))


def test_tracks_that_die_undecided_are_not_kept_for_ever():
    belt = BeltMotion(50.0)
    f = MarkFilter(BeltFrame("+x", 12.0, 640, 480), belt)
    from daemon.vision.detect import Blob

    speck = Blob(320.0, 240.0, 30.0, 30.0, 0.0, 700.0, False, colour=(90.0, 90.0, 90.0))
    for tid in range(5000):  # specks: each a track of its own that never emits a detection
        f.detections(TrackUpdate(blob_tracks=[tid]), [speck])
    assert len(f._chroma) <= 256


def test_a_chance_cluster_of_votes_where_votes_are_dense_is_no_loop():
    # The votes a 4-minute clip of tomatoes on an unmarked belt gathered (travel between alike
    # produce, cm): 7 fall within 16.6 cm of 1655.8, 8 times the mean over the whole span, but
    # short travels gather more votes than long ones, and the windows beside hold 1.4 each.
    votes = json.loads((Path(__file__).parent / "data" / "marks" / "chance_votes.json").read_text())
    marks = BeltMarks(view_cm=53.3)
    marks._votes.extend(votes)
    marks._loop()
    assert marks.loop_cm is None
    # The same votes with a belt's marks on top: 12 more at one travel are a loop.
    marks._votes.extend([720.0 + 0.3 * k for k in range(12)])
    marks._loop()
    assert marks.loop_cm == pytest.approx(721.6, abs=2.0)
