import numpy as np
import pytest

from daemon.config import TrackConfig
from daemon.vision.belt import BeltFrame, BeltMotion
from daemon.vision.detect import Blob
from daemon.vision.track import Tracker

PPC = 12.0


def blob(cx, cy, r=30.0, clipped=None):
    if clipped is None:
        clipped = cx - r < 2 or cx + r > 638
    return Blob(cx, cy, 2 * r / 1.4142, 2 * r / 1.4142, 0.0, 3.14 * r * r, clipped)


def run(positions_per_frame, speed=50.0):
    belt = BeltMotion(speed)
    geom = BeltFrame("+x", PPC, 640, 480)
    tr = Tracker("anterior", TrackConfig(), geom, belt)
    detections, finished = [], []
    for f, blobs in enumerate(positions_per_frame):
        t = f / 30
        up = tr.update(f, t, blobs)
        belt.advance(t, up.speed_samples)
        detections += up.detections
        finished += up.finished
    up = tr.flush()
    return detections + up.detections, finished + up.finished, belt, tr


def test_two_objects_moving_with_the_belt_make_two_tracks_and_measure_speed():
    frames = [[blob(100 + 15 * f, 150), blob(40 + 15 * f, 330)] for f in range(30)]
    dets, finished, belt, _ = run(frames, speed=40.0)  # nominal is wrong: 15 px/frame = 37.5 cm/s
    assert len(finished) == 2
    assert {d["track"] for d in dets} == {finished[0].id, finished[1].id}
    assert abs(belt.speed_cm_s - 37.5) < 0.5
    a = next(s for s in finished if abs(s.across_cm - (150 - 240) / PPC) < 1)
    assert a.hits == 30


def test_a_stop_keeps_the_track():
    xs = [100 + 15 * f for f in range(10)] + [235] * 20 + [235 + 15 * f for f in range(1, 10)]
    dets, finished, belt, _ = run([[blob(x, 240)] for x in xs])
    assert len(finished) == 1 and finished[0].hits == len(xs)


def test_clipped_entry_is_placed_from_the_full_view_even_with_its_centre_outside():
    # A 42 px square (circumscribing radius 30) entering at 15 px per frame: true centres
    # -20, -5, 10, 25, 40, ...; while it is cut by the image edge, the box covers only the part
    # in view and its centre is wrong.
    true = [-20 + 15 * f for f in range(12)]
    frames = []
    for x in true:
        left, right = max(0.0, x - 21), x + 21
        b = Blob((left + right) / 2, 240, right - left, 42, 0.0, 42 * (right - left), left == 0)
        frames.append([b])
    dets, _, _, _ = run(frames, speed=37.5)
    by_frame = {d["frame"]: d["cx"] for d in dets}
    # Frames 0 and 1: centre outside the image, yet part of the object is in view: a detection
    # of it, placed where it is, on the one track the object has.
    assert all(abs(by_frame[f] - x) < 1.5 for f, x in enumerate(true))
    assert len({d["track"] for d in dets}) == 1


def test_clipped_object_parked_at_the_edge_is_placed_by_its_own_edge():
    """The belt slows and stops while the object is half out of view: belt travel from its last
    whole view would overshoot; its edge still in view does not."""
    xs = [400 + 15 * f for f in range(12)] + [583 + 8, 583 + 12, 583 + 14] + [583 + 15] * 20
    frames = []
    for x in xs:
        left, right = x - 21, min(639.0, x + 21)
        b = Blob((left + right) / 2, 240, right - left, 42, 0.0, 42 * (right - left), right == 639)
        frames.append([b])
    dets, _, belt, _ = run(frames, speed=37.5)
    last = [d for d in dets if d["frame"] >= len(xs) - 5]
    assert len(last) == 5 and all(abs(d["cx"] - 598) < 2 for d in last)
    assert belt.speed_cm_s < 1.0  # the clipped edge alone showed the stop


def test_a_cut_blob_tells_the_speed_only_when_no_whole_view_does():
    # One object entering, cut by the edge, whose box edge runs ahead (a cut blob's box turns
    # and grows as more of it shows), beside a whole object moving 15 px a frame.
    def entering(f):
        right = 20 + 25 * f  # the box's own edge: 25 px a frame, not the belt's 15
        return Blob(right / 2, 100, right, 42, 0.0, 42.0 * right, True)

    geom = BeltFrame("+x", PPC, 640, 480)
    tr = Tracker("anterior", TrackConfig(), geom, BeltMotion(37.5))
    both, alone = [], []
    for f in range(4):
        both += tr.update(f, f / 30, [blob(300 + 15 * f, 300), entering(f)]).speed_samples
    assert both and all(v == pytest.approx(37.5) for v in both)
    tr = Tracker("anterior", TrackConfig(), geom, BeltMotion(37.5))
    for f in range(4):
        alone += tr.update(f, f / 30, [entering(f)]).speed_samples
    assert alone and all(v == pytest.approx(62.5) for v in alone)  # all there is: it counts


def test_a_cut_blob_near_the_prediction_counts_as_the_prediction():
    # A whole object leaves at 15 px a frame (37.5 cm/s); then only a cut blob is in view, its
    # box edge running 16.5 px a frame (41.25 cm/s, within the tolerance of the prediction).
    # Taken at its value, such a sample (55 or 66 cm/s on the twin's 50 cm/s belt) became the
    # speed and was extrapolated through the empty ticks after it: the next objects 4-8 cm
    # ahead at the jet. It tells only that the belt moved as predicted.
    geom = BeltFrame("+x", PPC, 640, 480)
    belt = BeltMotion(37.5)
    tr = Tracker("anterior", TrackConfig(), geom, belt)
    for f in range(20):
        up = tr.update(f, f / 30, [blob(100 + 15 * f, 300)])
        belt.advance(f / 30, up.speed_samples)
    coarse = []
    for f in range(20, 24):
        right = 20 + 16.5 * (f - 20)
        cut = Blob(right / 2, 100, right, 42, 0.0, 42.0 * right, True)
        up = tr.update(f, f / 30, [cut])
        coarse += up.speed_samples
        belt.advance(f / 30, up.speed_samples)
    assert coarse and all(v == pytest.approx(37.5, abs=1e-6) for v in coarse)
    assert belt.speed_cm_s == pytest.approx(37.5, abs=1e-6)


def test_short_blips_are_not_tracks():
    frames = [[blob(300, 240)]] * 2 + [[]] * 10
    dets, finished, _, tr = run(frames)
    assert dets == [] and finished == [] and tr.noise_tracks == 1


def test_missed_frames_within_the_limit_do_not_split_a_track():
    frames = [[blob(100 + 15 * f, 240)] if f not in (5, 6) else [] for f in range(20)]
    _, finished, _, _ = run(frames, speed=37.5)
    assert len(finished) == 1 and finished[0].hits == 18


def test_a_gap_in_the_stamps_is_followed_by_belt_travel():
    # The camera lost frame 8: the next frame's stamp is two periods on, and the objects two belt
    # steps on. Prediction by travel over the stamped time keeps both tracks whole.
    belt = BeltMotion(37.5)  # 15 px per frame at 12 px/cm
    geom = BeltFrame("+x", PPC, 640, 480)
    tr = Tracker("anterior", TrackConfig(), geom, belt)
    for f in [*range(8), *range(9, 16)]:
        x = 100 + 15 * f
        up = tr.update(f, f / 30, [blob(x, 150), blob(x - 60, 330)])
        belt.advance(f / 30, up.speed_samples)
    assert len(tr.active) == 2 and all(len(t.obs) == 15 for t in tr.active)
    assert belt.speed_cm_s == pytest.approx(37.5)


def box(cx, cy, w, h):
    return Blob(cx, cy, w, h, 0.0, w * h, cx - w / 2 < 2 or cx + w / 2 > 638)


def test_a_track_seen_whole_for_ten_frames_is_not_cut_in_two_later():
    # A 64 x 30 px object at 15 px per frame; in frames 14..19 the splitter cuts it in two.
    frames = []
    for f in range(30):
        x = 60 + 15 * f
        if 14 <= f <= 19:
            frames.append([box(x - 16, 240, 32, 30), box(x + 16, 240, 32, 30)])
        else:
            frames.append([box(x, 240, 64, 30)])
    dets, finished, belt, _ = run(frames, speed=37.5)
    assert len(finished) == 1 and finished[0].hits == 30
    cut = [d for d in dets if 14 <= d["frame"] <= 19]
    assert len(cut) == 6 and all(abs(d["cx"] - (60 + 15 * d["frame"])) < 1.5 for d in cut)
    assert belt.speed_cm_s == pytest.approx(37.5, abs=0.5)


def test_a_young_track_cut_in_two_is_the_splitter_s_call():
    # Seen whole for 3 frames only: no history to overrule the splitter with.
    frames = [[box(60 + 15 * f, 240, 64, 30)] for f in range(3)]
    frames += [[box(60 + 15 * f - 16, 240, 32, 30), box(60 + 15 * f + 16, 240, 32, 30)]
               for f in range(3, 20)]
    _, finished, _, _ = run(frames, speed=37.5)
    assert len(finished) == 2


def test_two_tracks_that_entered_apart_stay_two_while_they_touch():
    # Two 40 px objects 60 px apart along the belt; from frame 14 to 24 the detector sees one
    # blob over both (touching, not split), longer than max_missed; then they part.
    frames = []
    for f in range(34):
        a, b = 120 + 15 * f, 60 + 15 * f
        if 14 <= f <= 24:
            frames.append([box((a + b) / 2, 240, 100, 40)])
        else:
            frames.append([box(a, 240, 40, 40), box(b, 240, 40, 40)])
    dets, finished, belt, _ = run(frames, speed=37.5)
    assert len(finished) == 2 and all(s.hits == 34 for s in finished)
    for s in finished:
        own = sorted((d["frame"], d["cx"]) for d in dets if d["track"] == s.id)
        start = own[0][1]
        assert [f for f, _ in own] == list(range(34))
        assert all(abs(cx - (start + 15 * f)) < 1.5 for f, cx in own)
    assert belt.speed_cm_s == pytest.approx(37.5, abs=0.5)


def test_two_pieces_that_entered_touching_are_not_carried_on_as_two():
    # One object the splitter cut from the start (two touching 40 px halves), whole from frame
    # 14: nothing says they are two objects, so the merged blob is not reported twice.
    frames = []
    for f in range(34):
        x = 90 + 15 * f
        if f >= 14:
            frames.append([box(x, 240, 80, 40)])
        else:
            frames.append([box(x + 20, 240, 40, 40), box(x - 20, 240, 40, 40)])
    dets, _, _, _ = run(frames, speed=37.5)
    per_frame = [sum(1 for d in dets if d["frame"] == f) for f in range(18, 34)]
    assert per_frame == [1] * 16


def test_a_lone_seam_clipped_by_both_belt_edges_keeps_the_odometer_on_the_belt():
    # A seam across the belt, alone in view, at 15 px per frame: each of its two edges jitters
    # by up to 2 px (MOG2 on a thin line). Clipped across only, it is followed by its centre;
    # followed by one edge, the samples swung by up to a quarter of the speed and the odometer,
    # refusing some and taking others, left the belt by up to 2.3 cm in one second.
    for seed in range(6):
        rng = np.random.default_rng(seed)
        jl, jr = rng.integers(-2, 3, 30), rng.integers(-2, 3, 30)
        frames = []
        for f in range(30):
            left, right = 142.0 + 15 * f + jl[f], 158.0 + 15 * f + jr[f]
            b = Blob((left + right) / 2, 240.0, right - left, 280.0, 0.0, 280 * (right - left),
                     True, clipped_along=False)
            frames.append([b])
        _, _, belt, _ = run(frames, speed=37.5)
        assert abs(belt.odometer(29 / 30) - 37.5 * 29 / 30) < 0.5, seed


def _cut_for_a_while(cut_frames):
    # A 64 x 30 px object at 15 px per frame, whole except in cut_frames, where the splitter
    # cuts off its left 24 px (the track keeps the bigger piece, a new one takes the smaller).
    frames = []
    for f in range(34):
        x = 60 + 15 * f
        if f in cut_frames:
            frames.append([box(x + 12, 240, 40, 30), box(x - 20, 240, 24, 30)])
        else:
            frames.append([box(x, 240, 64, 30)])
    return frames


def test_a_young_track_cut_for_a_few_frames_is_one_object_with_its_piece():
    # Whole for 5 frames (too young to overrule the splitter then), cut for 6, whole again:
    # the piece became a track of its own, but it was this object.
    _, finished, _, tr = run(_cut_for_a_while(range(5, 11)), speed=37.5)
    assert len(finished) == 2
    piece, whole = sorted(finished, key=lambda s: s.hits)
    assert piece.same_as is None and whole.same_as == piece.id
    assert tr.pieces == 1


def test_two_touching_objects_that_never_part_are_not_pieces_of_one():
    # Two 40 px objects side by side along the belt, touching for their whole pass.
    frames = [[box(100 + 15 * f, 240, 40, 40), box(60 + 15 * f, 240, 40, 40)] for f in range(34)]
    _, finished, _, tr = run(frames, speed=37.5)
    assert len(finished) == 2 and all(s.same_as is None for s in finished)
    assert tr.pieces == 0


def test_an_object_cut_in_halves_for_its_whole_pass_stays_the_splitter_s_call():
    # Cut from frame 3 to the end: the two halves' centres lie outside each other's box.
    _, finished, _, _ = run(_cut_for_a_while(range(3, 34)), speed=37.5)
    assert len(finished) == 2 and all(s.same_as is None for s in finished)



def _speed_samples(frames: list, speed: float, advance: bool,
                   quantum: float = 1.0) -> list[float]:
    """The speed samples a tracker gives over frames at 30 fps (advance: the belt estimate is
    fed them, as in the pipeline; quantum: the blob centre's step, which sets how many frames
    a sample spans)."""
    belt = BeltMotion(speed)
    tr = Tracker("anterior", TrackConfig(), BeltFrame("+x", PPC, 640, 480), belt,
                 centre_quantum_px=quantum)
    samples: list[float] = []
    for f, blobs in enumerate(frames):
        up = tr.update(f, f / 30, blobs)
        if advance:
            belt.advance(f / 30, up.speed_samples)
        samples += up.speed_samples
    return samples

# Blob-centre quanta for which a sample spans one, two and three frames (37.5 cm/s at 12 px/cm
# is 450 px/s; four quanta of it): a sample over several frames must not span a refused step.
SPANS = pytest.mark.parametrize("quantum", [1.0, 8.0, 12.0], ids=["1-frame", "2-frame", "3-frame"])


@SPANS
def test_a_merge_or_a_split_is_no_speed_sample(quantum):
    # A 40 px object at 15 px per frame (37.5 cm/s); in frames 10..12 its blob takes in a
    # neighbour's 60 px behind it (the centre jumps back 30 px), then they part again.
    frames = []
    for f in range(24):
        x = 100 + 15 * f
        frames.append([box(x - 30, 240, 100, 40) if 10 <= f <= 12 else box(x, 240, 40, 40)])
    samples = _speed_samples(frames, 37.5, advance=False, quantum=quantum)
    assert samples and all(s == pytest.approx(37.5, abs=0.5) for s in samples)


def test_a_track_merged_into_a_neighbour_that_came_into_view_apart_is_no_piece_of_it():
    # A 40 px object and, from the next frame, a 60 px one touching it from behind; from frame 8
    # the detector sees one blob over both (not split), nearer the second: the first track ends
    # inside the second's blob. The second came into view as a blob of its own: no piece.
    frames = []
    for f in range(34):
        x = 100 + 15 * f
        if f >= 8:
            frames.append([box(x - 30, 240, 100, 40)])
        else:
            frames.append([box(x, 240, 40, 40)] + ([box(x - 50, 240, 60, 40)] if f else []))
    _, finished, _, tr = run(frames, speed=37.5)
    assert len(finished) == 2 and all(s.same_as is None for s in finished)


@SPANS
def test_a_touching_pair_cut_anew_is_no_speed_sample(quantum):
    # Two 40 px objects touching along the belt at 15 px per frame (37.5 cm/s). From frame 4
    # the splitter cuts the pair differently every other frame: a 10 px piece between them,
    # the rear one's blob 30 px (its centre 5 px back, within the area test's factor). Each
    # track's centre then moves by the change of cut, ±12.5 cm/s, not by the belt; on the
    # hard-case clip such samples bent the speed to a stop that was not.
    frames = []
    for f in range(24):
        x = 100 + 15 * f
        front = box(x, 240, 40, 40)
        if f >= 4 and f % 2:
            frames.append([front, box(x - 45, 240, 30, 40), box(x - 25, 240, 10, 40)])
        else:
            frames.append([front, box(x - 40, 240, 40, 40)])
    samples = _speed_samples(frames, 37.5, advance=True, quantum=quantum)
    assert len(samples) >= 6 and all(s == pytest.approx(37.5, abs=0.5) for s in samples)


def _coloured(cx, cy, w, h, colour):
    return Blob(cx, cy, w, h, 0.0, w * h, cx - w / 2 < 2 or cx + w / 2 > 638, colour=colour)


def test_a_track_knows_the_colours_of_the_neighbours_it_touched_for_most_of_its_pass():
    # A green object touching a red one behind it for its whole pass, and a grey one beside
    # the red one that touches it for its first 7 frames only, drifting off sideways.
    green, red, grey = (40.0, 120.0, 40.0), (30.0, 30.0, 140.0), (90.0, 90.0, 90.0)
    frames = []
    for f in range(34):
        x = 100 + 15 * f
        frames.append([_coloured(x, 240, 40, 40, green), _coloured(x - 40, 240, 40, 40, red),
                       _coloured(x - 45, 262 + 3 * f, 40, 40, grey)])
    _, finished, _, _ = run(frames, speed=37.5)
    assert len(finished) == 3
    by_colour = {round(s.chroma[1], 2): s for s in finished}
    g, r, k = by_colour[0.6], by_colour[0.15], by_colour[0.33]
    assert len(g.neighbours) == 1 and g.neighbours[0] == pytest.approx(r.chroma, abs=1e-3)
    assert len(r.neighbours) == 1 and r.neighbours[0] == pytest.approx(g.chroma, abs=1e-3)
    assert k.neighbours == ()


def test_a_slow_belt_at_a_high_frame_rate_keeps_its_speed_though_centres_step_whole_pixels():
    # 7 cm/s at 90 fps and 12 px/cm: 0.93 px a frame. A large uniform object's centre, found at
    # the detector's half scale, moves in steps of 2 px: one-frame samples read 0, 15 or 30
    # cm/s, never 7. Fed them, the odometer confirmed the zeros as slowdowns and fell 12 % short
    # here (on a rendered clip it ended at 0 cm/s); samples over sample_s (4 x 2 px) read 7.
    fps, speed, quantum = 90.0, 7.0, 2.0
    belt = BeltMotion(speed)
    tr = Tracker("anterior", TrackConfig(), BeltFrame("+x", PPC, 640, 480), belt,
                 centre_quantum_px=quantum)
    assert tr.sample_s == pytest.approx(4 * quantum / (speed * PPC))
    for f in range(1, 540):  # 6 s: the object crosses from x = 100 to 604
        x = 100.0 + speed * PPC * f / fps
        up = tr.update(f, f / fps, [box(quantum * round(x / quantum), 240, 120, 90)])
        belt.advance(f / fps, up.speed_samples)
    assert belt.speed_cm_s == pytest.approx(speed, rel=0.02)
    assert belt.travel(1 / fps, 539 / fps) == pytest.approx(speed * 538 / fps, rel=0.02)


@pytest.mark.parametrize("quantum", [8.0, 12.0], ids=["2-frame", "3-frame"])
def test_a_sample_over_several_frames_starts_after_a_contact_changed(quantum):
    # As above, but cut anew once for good: from frame 10 a 10 px piece lies between the pair
    # and the rear blob is 30 px, its centre 5 px back. The one-frame sample across the change
    # is refused; a sample spanning two or three frames must not reach back across it either.
    frames = []
    for f in range(30):
        x = 100 + 15 * f
        front = box(x, 240, 40, 40)
        if f >= 10:
            frames.append([front, box(x - 45, 240, 30, 40), box(x - 25, 240, 10, 40)])
        else:
            frames.append([front, box(x - 40, 240, 40, 40)])
    samples = _speed_samples(frames, 37.5, advance=True, quantum=quantum)
    assert len(samples) >= 6 and all(s == pytest.approx(37.5, abs=0.5) for s in samples)
