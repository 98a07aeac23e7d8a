from dataclasses import replace

import pytest

from daemon.config import ObserveConfig
from daemon.observe import Observer
from daemon.vision.belt import BeltMotion
from daemon.vision.track import TrackSummary

HALF = 26.7  # posterior half view, cm


def summary(tid, camera, mark, across=0.0, radius=3.0):
    return TrackSummary(
        tid, camera, 0, 0, 0.0, 0.0, mark, across, radius, (90.0, 90.0, 90.0), 20, ()
    )


def observer(belt):
    return Observer(ObserveConfig(), 90.0, HALF, belt, settle_cm=15.0)


def drive(belt, obs, seconds, speed=50.0, t0=0.0):
    labels = []
    t = t0
    while t < t0 + seconds:
        belt.advance(t, [speed])
        labels += [lab.event() for lab in obs.update(int(t * 30), t)]
        t += 1 / 30
    return labels, t


def test_present_object_is_kept_and_absent_one_removed():
    belt = BeltMotion(50.0)
    obs = observer(belt)
    obs.add_anterior(summary(1, "anterior", 10.0, across=2.0))
    obs.add_anterior(summary(2, "anterior", 30.0, across=-4.0))
    obs.add_posterior(summary(3, "posterior", 100.0 + 1.0, across=2.5))  # 1 cm off: within d
    labels, _ = drive(belt, obs, 4.0)
    got = {e["track"]: e["removed"] for e in labels}
    assert got == {1: False, 2: True}
    assert obs.stats.removed == 1 and obs.stats.labels == 2


def test_removed_is_not_called_before_the_belt_has_carried_it_past():
    belt = BeltMotion(50.0)
    obs = observer(belt)
    obs.add_anterior(summary(1, "anterior", 0.0))
    # 90 + 26.7 + 3 + 15 cm must pass: 2.7 s at 50 cm/s.
    labels, t = drive(belt, obs, 2.5)
    assert labels == []
    labels, _ = drive(belt, obs, 0.4, t0=t)
    assert [e["removed"] for e in labels] == [True]


def test_a_belt_stop_seen_by_nobody_does_not_fake_a_removal():
    belt = BeltMotion(50.0)
    obs = observer(belt)
    obs.add_anterior(summary(1, "anterior", 0.0))
    belt.advance(0.0, [50.0])
    belt.advance(1.0, [50.0])
    for i in range(1, 200):  # no measurements for 6 s: speed unknown
        belt.advance(1.0 + i / 30, [])
        assert obs.update(i, 1.0 + i / 30) == []


def test_moved_object_is_kept_and_far_stranger_is_an_orphan():
    belt = BeltMotion(50.0)
    obs = observer(belt)
    obs.add_anterior(summary(1, "anterior", 0.0, across=0.0, radius=3.0))
    obs.add_posterior(summary(2, "posterior", 90.0 + 1.0, across=6.0, radius=3.2))  # nudged 6 cm
    obs.add_posterior(summary(3, "posterior", 90.0 + 40.0, across=0.0))  # dropped onto the belt
    labels, _ = drive(belt, obs, 8.0)
    assert [(e["track"], e["removed"], e["moved"]) for e in labels] == [(1, False, True)]
    obs.finish()
    assert obs.stats.orphans == 1


def test_distance_correction_is_learned_from_matches():
    belt = BeltMotion(50.0)
    obs = observer(belt)
    for i in range(10):
        obs.add_anterior(summary(i, "anterior", 20.0 * i))
        obs.add_posterior(summary(100 + i, "posterior", 20.0 * i + 92.0))  # tape said 90, it's 92
    drive(belt, obs, 8.0)
    assert obs.offset_cm == pytest.approx(2.0)


def look(tid, camera, mark, across=0.0, radius=3.0, colour=(40.0, 60.0, 150.0), elongation=1.1):
    s = sum(colour)
    return replace(
        summary(tid, camera, mark, across, radius),
        colour=colour,
        chroma=(colour[0] / s, colour[1] / s, colour[2] / s),
        elongation=elongation,
    )


def test_colour_is_compared_whatever_the_brightness_of_each_view():
    # The posterior camera sees everything 1.8x brighter (a light belt normalised otherwise, an
    # exposure step): the same object, still the same colour.
    belt = BeltMotion(50.0)
    obs = observer(belt)
    obs.add_anterior(look(1, "anterior", 0.0))
    obs.add_posterior(look(2, "posterior", 90.5, colour=(72.0, 108.0, 270.0)))
    labels, _ = drive(belt, obs, 4.0)
    assert [(e["track"], e["removed"], e["moved"]) for e in labels] == [(1, False, False)]


def test_a_moved_neighbour_is_matched_by_travel_size_shape_and_colour_together():
    belt = BeltMotion(50.0)
    obs = observer(belt)
    # A round red object, and an orange cucumber beside it; both nudged by the worker.
    obs.add_anterior(look(1, "anterior", 0.0, across=-4.0))
    obs.add_anterior(look(2, "anterior", 2.0, across=5.0, colour=(30.0, 110.0, 160.0),
                          elongation=3.0))
    # Posterior: the cucumber moved 4 cm sideways and turned (its elongation stays); a red
    # round object moved 5 cm. Each belongs to its own origin, not to the nearer stranger.
    obs.add_posterior(look(3, "posterior", 92.0, across=1.0, colour=(30.0, 110.0, 160.0),
                           elongation=2.9))
    obs.add_posterior(look(4, "posterior", 90.0, across=0.5))
    labels, _ = drive(belt, obs, 8.0)
    got = {e["track"]: (e["removed"], e["posterior_track"]) for e in labels}
    assert got == {1: (False, 4), 2: (False, 3)}


def test_a_stranger_of_another_shape_or_colour_does_not_keep_a_removed_object():
    for other in ({"elongation": 3.0}, {"colour": (150.0, 60.0, 40.0)}, {"radius": 5.0}):
        belt = BeltMotion(50.0)
        obs = observer(belt)
        obs.add_anterior(look(1, "anterior", 0.0))  # taken by the worker
        obs.add_posterior(look(2, "posterior", 90.0, across=5.0, **other))  # a neighbour
        labels, _ = drive(belt, obs, 8.0)
        assert [(e["track"], e["removed"]) for e in labels] == [(1, True)], other


def test_a_second_track_of_one_object_is_filed_under_the_first():
    obs = observer(BeltMotion(50.0))
    first = replace(summary(1, "anterior", 10.0), first_frame=0, last_frame=9)
    second = replace(summary(2, "anterior", 10.3), first_frame=12, last_frame=20)
    beside = replace(summary(3, "anterior", 30.0), first_frame=12, last_frame=20)
    assert obs.add_anterior(first) == 1
    assert obs.add_anterior(second) == 1  # stitched: its label, and any jet, are the first's
    assert obs.add_anterior(beside) == 3
    assert [tr.id for tr in obs.pending] == [1, 3] and obs.stats.stitched == 1


def test_pending_tracks_are_bounded_while_no_posterior_frame_comes():
    from daemon.observe import MAX_PENDING

    obs = observer(BeltMotion(50.0))
    for i in range(MAX_PENDING + 5):
        # Apart on the belt and in time: each its own object.
        obs.add_anterior(replace(summary(i + 1, "anterior", 20.0 * i), first_frame=3 * i,
                                 last_frame=3 * i + 1))
    assert len(obs.pending) == MAX_PENDING
    assert [tr.id for tr in obs.drain_unlabelled()] == [1, 2, 3, 4, 5]
    assert obs.stats.blind == 5


def test_an_object_between_the_views_through_an_unseen_stop_is_found_after_it():
    # Both views empty for 6 s while the belt stood (2 s at speed, then stopped): the odometer
    # went on at 50 cm/s, a guess. Once the belt is measured again, the object between the
    # views is not called removed at once: it appears in the posterior view later on the
    # odometer than belt travel put it, and is the one found there.
    belt = BeltMotion(50.0)
    obs = observer(belt)
    obs.add_anterior(summary(1, "anterior", 0.0, across=2.0))
    _, t = drive(belt, obs, 1.0)  # measured: 50 cm
    for _ in range(180):  # nothing measured for 6 s: extrapolated 300 cm, really ~0
        t += 1 / 30
        belt.advance(t, [])
        assert obs.update(int(t * 30), t) == []
    labels, t = drive(belt, obs, 0.2, t0=t)  # measured again, the object not yet in view
    assert labels == []
    # It crosses the posterior view centre after 40 cm more of real travel: on the odometer,
    # ~300 cm (the guess) later than where the travel puts it.
    guess = belt.guessed_cm(0.0, belt.confirmed_odometer())
    assert guess > 250.0
    obs.add_posterior(summary(2, "posterior", 90.0 + guess + 0.5, across=2.3))
    labels, _ = drive(belt, obs, 0.5, t0=t)
    assert [(e["track"], e["removed"], e["posterior_track"]) for e in labels] == [(1, False, 2)]


def test_a_kept_object_found_where_travel_put_it_across_a_gap_settles_the_guess():
    # Both views empty for 0.6 s: the odometer's 30 cm then are a guess, and an object that
    # crossed the anterior view before it waits 30 cm more before it can be called removed
    # (the belt may have stood). A kept object seen on both sides of the gap, found where
    # travel put it, shows that the belt ran: the removed one is called at once, not 30 cm
    # later (at the end of a recording: not left unlabelled).
    belt = BeltMotion(50.0)
    obs = observer(belt)
    obs.add_anterior(summary(1, "anterior", 0.0))  # the worker takes it
    obs.add_anterior(replace(summary(2, "anterior", 20.0, across=5.0), first_frame=30,
                             last_frame=31))
    _, t = drive(belt, obs, 1.0)
    for _ in range(18):
        t += 1 / 30
        belt.advance(t, [])
    # Measured again; object 2 crosses the posterior view centre where travel puts it.
    labels, t = drive(belt, obs, 1.2, t0=t)
    assert belt.guessed_cm(0.0, 1e9) > 25.0
    # 1 would be due after 90 + 26.7 + 3 + 15 cm, but waits for the guess too
    assert 134.7 < belt.confirmed_odometer() < 134.7 + 25.0
    assert labels == []
    obs.add_posterior(summary(3, "posterior", 110.5, across=5.2))
    labels, _ = drive(belt, obs, 1 / 30, t0=t)
    assert sorted((e["track"], e["removed"]) for e in labels) == [(1, True), (2, False)]
    assert belt.guessed_cm(0.0, 1e9) == 0.0


def test_a_match_found_across_an_unseen_stop_does_not_move_the_distance_correction():
    # The object found after an unseen stop lies the guessed travel (~300 cm) further on the
    # odometer than belt travel puts it: that says nothing of the distance between the views.
    # Learned as the distance correction, it made every later object, found where belt
    # travel puts it, be called removed.
    belt = BeltMotion(50.0)
    obs = observer(belt)
    obs.add_anterior(summary(1, "anterior", 0.0, across=2.0))
    _, t = drive(belt, obs, 1.0)
    for _ in range(180):  # nothing measured for 6 s: extrapolated 300 cm, really ~0
        t += 1 / 30
        belt.advance(t, [])
        obs.update(int(t * 30), t)
    _, t = drive(belt, obs, 0.2, t0=t)
    guess = belt.guessed_cm(0.0, belt.confirmed_odometer())
    obs.add_posterior(summary(2, "posterior", 90.0 + guess + 0.5, across=2.3))
    labels, t = drive(belt, obs, 0.5, t0=t)
    assert [(e["track"], e["removed"]) for e in labels] == [(1, False)]
    assert obs.offset_cm == pytest.approx(0.0)
    mark = belt.confirmed_odometer()
    obs.add_anterior(summary(3, "anterior", mark, across=-4.0))
    obs.add_posterior(summary(4, "posterior", mark + 90.3, across=-4.1))
    labels, _ = drive(belt, obs, 8.0, t0=t)
    assert [(e["track"], e["removed"], e["posterior_track"]) for e in labels] == [(3, False, 4)]


def test_a_track_the_tracker_calls_a_piece_of_another_shares_its_label():
    # The two tracks overlap in time (the splitter cut the object for a few frames), so only
    # the tracker's word joins them: one label, under the first id.
    belt = BeltMotion(50.0)
    obs = observer(belt)
    first = replace(summary(1, "anterior", 10.0), first_frame=0, last_frame=20, hits=12)
    piece = replace(summary(2, "anterior", 10.5), first_frame=10, last_frame=30, hits=18,
                    same_as=1)
    obs.add_anterior(first)
    assert obs.add_anterior(piece) == 1
    obs.add_posterior(summary(3, "posterior", 100.0))
    obs.add_posterior(replace(summary(4, "posterior", 101.0), same_as=3))
    labels, _ = drive(belt, obs, 4.0)
    assert [(e["track"], e["removed"]) for e in labels] == [(1, False)]
    assert len(obs.posterior) <= 1 and obs.stats.orphans == 0


# Chromaticities measured on the 20-minute hard-case clip (docs/clock.md, "Labels per minute on
# the hard cases"): a cucumber touching a tomato for its whole anterior pass (object 825), its
# posterior view alone (the worker took the tomato), and the tomato.
CUCUMBER_TOUCHING = (0.2068, 0.4688, 0.3249)
CUCUMBER_ALONE = (0.2215, 0.5363, 0.2425)
TOMATO = (0.1523, 0.1944, 0.6531)


def test_a_colour_mixed_with_a_touching_neighbour_s_still_matches_its_view_alone():
    # 0.107 apart plainly (tolerance 0.1), but the anterior colour is the cucumber's own with
    # 20 % of the tomato it touched: with the neighbour known it is kept, the tomato removed.
    belt = BeltMotion(50.0)
    obs = observer(belt)
    obs.add_anterior(replace(summary(1, "anterior", 10.0, radius=5.0), chroma=CUCUMBER_TOUCHING,
                             neighbours=(TOMATO,)))
    obs.add_anterior(replace(summary(2, "anterior", 15.0, across=6.0, radius=4.0), chroma=TOMATO,
                             neighbours=(CUCUMBER_TOUCHING,)))
    obs.add_posterior(replace(summary(3, "posterior", 100.5, radius=5.0), chroma=CUCUMBER_ALONE))
    labels, _ = drive(belt, obs, 5.0)
    assert {e["track"]: e["removed"] for e in labels} == {1: False, 2: True}


def test_without_the_neighbour_the_mixed_colour_is_another_object_s():
    belt = BeltMotion(50.0)
    obs = observer(belt)
    obs.add_anterior(replace(summary(1, "anterior", 10.0, radius=5.0), chroma=CUCUMBER_TOUCHING))
    obs.add_posterior(replace(summary(3, "posterior", 100.5, radius=5.0), chroma=CUCUMBER_ALONE))
    labels, _ = drive(belt, obs, 5.0)
    assert [e["removed"] for e in labels] == [True]


def test_a_touching_neighbour_s_colour_excuses_no_mix_away_from_it():
    # The tomato, mixed with the cucumber it touched, at the very spot of a posterior cucumber:
    # the cucumber lies towards the tomato's neighbour, not at the tomato mixed with it.
    belt = BeltMotion(50.0)
    obs = observer(belt)
    obs.add_anterior(replace(summary(2, "anterior", 10.0, radius=5.0), chroma=TOMATO,
                             neighbours=(CUCUMBER_TOUCHING,)))
    obs.add_posterior(replace(summary(3, "posterior", 100.5, radius=5.0), chroma=CUCUMBER_ALONE,
                              neighbours=(TOMATO,)))
    labels, _ = drive(belt, obs, 5.0)
    assert [e["removed"] for e in labels] == [True]
