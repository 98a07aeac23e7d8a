from dataclasses import replace

import cv2
import numpy as np
import pytest

from daemon.config import DetectConfig, parse_config
from daemon.runtime.pipeline import build_pipeline
from daemon.sources.source import Frame
from daemon.vision.detect import Detector
from daemon.vision.exposure import ExposureGain
from daemon.vision.shadow import ShadowSide
from tests.synth import belt, disc, ellipse, shadow

PPC = 12.0


def warm(det: Detector, bg: np.ndarray, n: int = 30) -> None:
    for _ in range(n):
        assert det.detect(bg) == []


@pytest.mark.parametrize("scale", [0.5, 1.0])
def test_disc_found_at_its_centre_in_full_resolution_pixels(scale):
    det = Detector(DetectConfig(scale=scale), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg)
    blobs = det.detect(disc(bg, 333.0, 201.0, 40), learn=False)
    assert len(blobs) == 1
    b = blobs[0]
    assert abs(b.cx - 333.0) <= 1.0 and abs(b.cy - 201.0) <= 1.0
    assert 78 <= b.w <= 86 and 78 <= b.h <= 86
    assert not b.clipped


def test_region_of_interest_ignores_motion_outside_it():
    det = Detector(DetectConfig(), (640, 480), ((0, 100), (640, 100), (640, 380), (0, 380)), PPC)
    bg = belt()
    warm(det, bg)
    frame = disc(disc(bg, 320, 40, 30), 200, 240, 30)  # one off the belt, one on it
    blobs = det.detect(frame)
    assert [(round(b.cx), round(b.cy)) for b in blobs] == [(200, 240)]


def test_blob_touching_the_roi_edge_is_flagged_clipped():
    det = Detector(DetectConfig(), (640, 480), ((0, 100), (640, 100), (640, 380), (0, 380)), PPC)
    bg = belt()
    warm(det, bg)
    (b,) = det.detect(disc(bg, 10, 240, 35))
    assert b.clipped and b.ends_clipped


def test_a_seam_from_belt_edge_to_belt_edge_is_clipped_across_only():
    # A band across the belt (the ROI's rows 100-380) touches both belt edges: clipped, but its
    # along-belt ends are its own. A body cut off at the end of the view is clipped along.
    roi = ((0, 100), (640, 100), (640, 380), (0, 380))
    det = Detector(DetectConfig(), (640, 480), roi, PPC, "+x")
    bg = belt()
    warm(det, bg)
    seam = bg.copy()
    seam[90:390, 300:316] = (0, 200, 200)
    (b,) = det.detect(seam, learn=False)
    assert b.clipped and not b.ends_clipped
    (b,) = det.detect(disc(bg, 10, 240, 35), learn=False)
    assert b.clipped and b.ends_clipped


def test_small_specks_are_not_objects():
    det = Detector(DetectConfig(min_area_cm2=4.0), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg)
    assert det.detect(disc(bg, 300, 200, 5)) == []  # 0.5 cm^2 of noise


def test_frozen_background_does_not_absorb_a_parked_object():
    det = Detector(DetectConfig(history=50), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg)
    parked = disc(bg, 300, 240, 40)
    for _ in range(200):  # four histories: a learning model would have absorbed it
        blobs = det.detect(parked, learn=False)
    assert len(blobs) == 1
    learning = Detector(DetectConfig(history=50), (640, 480), None, PPC)
    warm(learning, bg)
    for _ in range(200):
        blobs = learning.detect(parked, learn=True)
    assert blobs == []  # the contrast case: without freezing it would vanish (and ghost later)


def test_exposure_jump_is_not_foreground():
    det = Detector(DetectConfig(), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg)
    brighter = np.clip(bg.astype(np.float32) * 1.3, 0, 255).astype(np.uint8)
    assert det.detect(brighter) == []
    without = Detector(DetectConfig(normalize_brightness=False), (640, 480), None, PPC)
    warm(without, bg)
    assert without.detect(brighter) != []


def test_a_busy_frame_is_never_refused():
    # Frames that are no picture are the sources' to reject (tests/test_integrity.py); the
    # detector takes every frame, however much in it changed.
    det = Detector(DetectConfig(), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg)
    crowded = bg
    for k in range(24):
        crowded = disc(crowded, 40 + 80 * (k % 8), 80 + 140 * (k // 8), 34, (30, 60 + 8 * k, 200))
    assert len(det.detect(crowded, learn=False)) == 24


def test_touching_discs_are_split_but_a_banana_is_not():
    det = Detector(DetectConfig(), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg)
    pair = disc(disc(bg, 250, 240, 40), 327, 240, 38, colour=(0, 120, 220))
    blobs = det.detect(pair, learn=False)
    assert sorted(round(b.cx / 10) for b in blobs) == [25, 33]
    banana = ellipse(bg, 320, 240, 70, 16, 20)
    assert len(det.detect(banana, learn=False)) == 1


def test_a_painted_line_is_not_an_object_but_a_disc_beside_it_is():
    # A 0.8 cm wide stripe of paint, long and plainly darker than the belt (no produce is
    # thinner than 1.4 cm), and an apple-sized disc of the same paint colour.
    det = Detector(replace(DetectConfig(), drop_thin=True), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg)
    frame = disc(bg, 450, 240, 40)
    frame[100:380, 200:210] = 20
    blobs = det.detect(frame)
    assert [(round(b.cx), round(b.cy)) for b in blobs] == [(450, 240)]
    assert det.stats.thin == 1


def test_an_object_coming_into_view_as_a_sliver_is_kept():
    det = Detector(replace(DetectConfig(), drop_thin=True), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg)
    (b,) = det.detect(disc(bg, -68, 240, 80))  # a 12 px sliver of a large part
    assert b.clipped


def test_a_piece_of_a_band_across_the_belt_is_not_an_object_but_a_disc_on_the_belt_is():
    # A splice across the belt (travel along x, so across is a column band), lighter than the
    # belt; MOG2 sees such a band in pieces on a grainy belt. A piece of it shares its colour
    # with the rest of the band across the belt; a disc shares nothing with the belt beside it.
    det = Detector(DetectConfig(), (640, 480), None, PPC, "+x")
    bg = belt()
    warm(det, bg)
    frame = disc(bg, 500, 240, 40)
    frame[:, 200:236] = 130
    det.detect(frame, learn=False)
    # What MOG2 saw of this frame: one piece of the band and the disc (the detector's image is
    # half size; the belt model's grid is every other pixel of it).
    seen = np.zeros((240, 320), np.uint8)
    seen[50:90, 100:118] = 1
    cv2.circle(seen, (250, 120), 20, 1, -1)
    det._grid_fg, det._line_sums = det.belt.coarse(seen) > 0, None
    assert det._in_band(seen[50:90, 100:118], 100, 50)
    assert not det._in_band(seen[100:141, 230:271], 230, 100)


def _taught_shadow_side(det: Detector, bg: np.ndarray, n: int = 40) -> None:
    # Shaded bodies, each casting its shadow down and right: the camera learns that side.
    for i in range(n):
        cx = 150 + 8 * (i % 10)
        det.detect(disc(shadow(bg, cx, 240, 40, 10, 10), cx, 240, 40, shaded=True), learn=False)
    assert det.shadow_side.towards_light() is not None


def test_flat_paint_is_not_an_object_but_a_shaded_body_of_its_colour_is():
    # A painted dot on the belt is lit exactly as the belt around it is and casts no shadow; a
    # fruit of the same size and colour is a 3D body, darker towards its rim. Only the body is
    # an object.
    det = Detector(replace(DetectConfig(), min_shading=0.02), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg)
    _taught_shadow_side(det, bg)
    frame = disc(disc(bg, 200, 240, 40), 450, 240, 40, shaded=True)
    blobs = det.detect(frame, learn=False)
    assert [(round(b.cx), round(b.cy)) for b in blobs] == [(450, 240)]
    assert det.stats.flat == 1
    # Paint at the view's border is not judged: an object coming into view may show too little.
    (edge,) = det.detect(disc(bg, 10, 240, 40), learn=False)
    assert edge.clipped


def test_a_flat_lit_body_is_kept_by_its_shadow_on_the_side_where_bodies_cast_theirs():
    # Under light from straight above a body can be lit as flat as paint, but it still darkens
    # the belt beside it on the side away from the light. A flat disc with such a shadow is kept;
    # the same disc with its "shadow" on the lit side (a darker stain beside a mark) is not.
    det = Detector(replace(DetectConfig(), min_shading=0.02), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg)
    _taught_shadow_side(det, bg)
    frame = disc(shadow(bg, 450, 240, 40, 10, 10), 450, 240, 40)
    frame = disc(shadow(frame, 200, 240, 40, -10, -10), 200, 240, 40)
    blobs = det.detect(frame, learn=False)
    assert [(round(b.cx), round(b.cy)) for b in blobs] == [(450, 240)]
    assert (det.stats.flat, det.stats.flat_kept) == (1, 1)


def test_a_flat_blob_is_kept_while_the_shadow_side_is_not_known():
    # Before any shaded body has shown which side shadows fall on, flat says nothing alone.
    det = Detector(replace(DetectConfig(), min_shading=0.02), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg)
    assert len(det.detect(disc(bg, 200, 240, 40), learn=False)) == 1
    assert (det.stats.flat, det.stats.flat_kept) == (0, 1)


def test_the_shadow_side_is_what_bodies_agree_on_not_the_belts_mottling():
    rng = np.random.default_rng(3)
    side = ShadowSide()
    for _ in range(500):  # leans of marks and mottling: any way
        side.learn(rng.normal(0.0, 0.1, 2))
    assert side.towards_light() is None
    assert side.shadowed(np.array([0.1, 0.0])) is None
    for _ in range(200):  # bodies lit from +x, shadows towards -x, noisy as the belt
        side.learn(np.array([0.05, 0.0]) + rng.normal(0.0, 0.1, 2))
    light = side.towards_light()
    assert light is not None and light[0] > 0.9
    assert side.shadowed(np.array([0.03, 0.01])) is True
    assert side.shadowed(np.array([-0.03, 0.01])) is False


def test_the_flat_test_is_off_by_default():
    # Off by default (its cost, docs/detection.md): min_shading = 0 keeps every flat disc.
    assert DetectConfig().min_shading == 0.0
    det = Detector(replace(DetectConfig(), min_shading=0.0), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg)
    assert len(det.detect(disc(bg, 200, 240, 40), learn=False)) == 1
    assert det.stats.flat == 0


def _mog2_reading(shape=(240, 320)) -> np.ndarray:
    """What MOG2 might return on the detector's image: 0 belt, 127 shadow, 255 certain."""
    return np.zeros(shape, np.uint8)


def test_a_body_mog2_is_torn_over_is_a_candidate_but_a_cast_shadow_and_a_stain_are_not():
    det = Detector(DetectConfig(faint_bodies=True), (640, 480), None, PPC)
    fg = _mog2_reading()
    rng = np.random.default_rng(1)
    yy, xx = np.mgrid[:240, :320]
    # A plum on a purple belt: over its whole disc MOG2 says shadow, with certain speckles.
    plum = (xx - 60) ** 2 + (yy - 120) ** 2 <= 20**2
    fg[plum] = np.where(rng.random(plum.sum()) < 0.35, 255, 127)
    # A solid body with its cast shadow beside it.
    body = (xx - 160) ** 2 + (yy - 120) ** 2 <= 20**2
    fg[((xx - 172) ** 2 + (yy - 128) ** 2 <= 22**2) & ~body] = 127
    fg[body] = 255
    # A stain of the belt's hue: shadow with a rare certain pixel.
    stain = (xx - 260) ** 2 + (yy - 120) ** 2 <= 20**2
    fg[stain] = np.where(rng.random(stain.sum()) < 0.03, 255, 127)
    mask = det._clean(cv2.inRange(fg, 254, 255))
    bodies = det._faint_bodies(fg, mask, det.roi_mask)
    n, _, stats, centres = cv2.connectedComponentsWithStats(bodies)
    assert n == 2  # background and the plum only
    assert abs(centres[1][0] - 60) <= 1 and abs(centres[1][1] - 120) <= 1
    assert stats[1][4] >= 0.9 * plum.sum()  # filled, not speckles


def test_exposure_gain_does_not_wander_over_minutes_of_belt():
    # A moving belt under drift, flicker and exposure steps, bright produce crossing part of
    # the view: the gain must keep bringing the light back to where it started. A reference that
    # takes in each corrected frame compounds the gain's errors (here -20 % in five minutes).
    rng = np.random.default_rng(1)
    n = 1200
    shading = rng.uniform(45, 70, n)  # the belt's light under each sampled pixel
    gain = ExposureGain()
    worst = 0.0
    for f in range(9000):  # five minutes at 30 fps
        light = (1 + 0.2 * np.sin(f / 300)) * (1 + 0.03 * np.sin(f * 2.1))
        light *= 1.25 if (f // 600) % 2 else 1.0
        x = (shading + rng.normal(0, 5, n)) * light
        if f % 90 < 40:
            x[(np.arange(n) + f * 7) % n < 100] = 170 * light
        g = gain.gain(np.clip(x, 0, 255).astype(np.uint8))
        worst = max(worst, abs(g * light - 1.0))
    assert worst < 0.08


def test_an_object_in_the_wake_of_a_bright_one_still_stands_out_of_the_belt():
    # At 60 fps an orange covers each pixel of its lane for ten frames. The belt's spread is
    # learned only where no object lies; learned under the orange too, even slowly, it rose
    # from 4 to 16 in the lane, and a cucumber 40 from the belt that followed 15 frames later
    # was dropped as faint for its whole pass (issue 9, geometry clip fps60).
    det = Detector(DetectConfig(), (640, 480), None, PPC)
    bg = belt()
    warm(det, bg, det.cfg.history)  # past MOG2's fast start, which would absorb the orange
    step, follow = 10, 15
    seen = []
    for k in range(90):
        frame = disc(bg, -60 + step * k, 240, 50, (40, 140, 240))
        cx = -60 + step * (k - follow)
        frame = ellipse(frame, cx, 240, 55, 14, 0, (70, 115, 70))
        blobs = det.detect(frame)
        if 80 <= cx <= 560:
            seen.append(any(abs(b.cx - cx) < 10 and abs(b.cy - 240) < 10 for b in blobs))
    assert len(seen) > 40 and all(seen)


def _slow_belt_with_a_large_part(det: Detector, travel_cm: float | None,
                                 arrive: int) -> tuple[int, int]:
    """A 25 x 14 cm uniform white part on a dark textured belt moving 0.75 px a frame (3 px/cm,
    160 x 120), after `arrive` frames of bare belt: the frames it was seen whole in, of those
    it was in full view."""
    w, h, ppc, step = 160, 120, 3.0, 0.75
    n = arrive + int((w + 25 * ppc) / step)
    rng = np.random.default_rng(1)
    length = int(n * step) + w + 20
    grain = cv2.GaussianBlur(rng.normal(0, 1, (h, length)).astype(np.float32), (0, 0), 1.0)
    texture = np.clip(40 + 40 * grain, 0, 255)
    whole = in_view = 0
    for k in range(n):
        shift = np.float32([[1, 0, k * step - (length - w - 10)], [0, 1, 0]])
        img = np.dstack([cv2.warpAffine(texture, shift, (w, h), flags=cv2.INTER_LINEAR)] * 3)
        cx = -25 * ppc / 2 + (k - arrive) * step
        if k >= arrive:
            cv2.ellipse(img, ((cx, 60), (25 * ppc, 14 * ppc), 0), (235, 235, 235), -1, cv2.LINE_AA)
        img = np.clip(img + rng.normal(0, 2.5, img.shape), 0, 255).astype(np.uint8)
        blobs = det.detect(img, travel_cm=travel_cm)
        if k >= arrive and 25 * ppc / 2 < cx < w - 25 * ppc / 2:
            in_view += 1
            whole += any(abs(b.cx - cx) < 5 and max(b.w, b.h) > 0.9 * 25 * ppc for b in blobs)
    return whole, in_view


def test_a_large_uniform_part_on_a_slow_belt_is_not_taken_into_the_background():
    # A memory of 100 frames of 2.5 cm of belt each. The belt moves 3 % of that a frame (a
    # slow belt filmed fast), so each pixel sees the part for 100 frames: a model that forgets
    # in frames takes it in while it crosses; one that forgets in belt travel does not. Each
    # meets it once its start-up (a running mean up to half the memory) is over.
    cfg = DetectConfig(history=100, history_cm=250.0)
    by_travel = _slow_belt_with_a_large_part(Detector(cfg, (160, 120), None, 3.0), 0.075, 1700)
    by_frames = _slow_belt_with_a_large_part(Detector(cfg, (160, 120), None, 3.0), None, 300)
    assert by_travel[1] > 100 and by_travel[0] == by_travel[1]
    assert by_frames[0] < by_frames[1] / 2
    # history_cm = 0 asks for frame-by-frame forgetting, travel or not.
    by_frames_again = Detector(replace(cfg, history_cm=0.0), (160, 120), None, 3.0)
    assert _slow_belt_with_a_large_part(by_frames_again, 0.075, 300) == by_frames


def test_mog2_learns_at_opencvs_rate_counted_in_belt_travel():
    # 500 frames of 5/3 cm each (50 cm/s at 30 fps): OpenCV's 1 / min(2 n, 500), n in frames of
    # that much belt, and never above a first frame's 1/2 (at 1 OpenCV would start afresh).
    reference = DetectConfig().history_cm / DetectConfig().history

    def rates(travel_cm, frames, cfg=None):
        det = Detector(cfg or DetectConfig(), (64, 48), None, PPC)
        return [det._mog_rate(True, travel_cm) for _ in range(frames)]

    at_reference = rates(reference, 400)
    assert at_reference[0] == pytest.approx(0.5) and at_reference[9] == pytest.approx(1 / 20)
    assert at_reference[-1] == pytest.approx(1 / 500)
    slow = rates(reference / 10, 3000)  # a tenth of the travel a frame: a tenth of the rate
    assert slow[0] == pytest.approx(0.5) and slow[-1] == pytest.approx(1 / 5000)
    assert max(rates(1e6, 3)) == 0.5
    assert rates(reference / 10, 2, replace(DetectConfig(), history_cm=0.0)) == [-1.0, -1.0]
    det = Detector(DetectConfig(), (64, 48), None, PPC)
    assert det._mog_rate(False, reference) == 0.0 and det._mog_rate(True, 0.0) == 0.0


def test_the_pipeline_hands_the_detector_each_frames_belt_travel():
    # A belt at 7 cm/s filmed at 90 fps moves 0.078 cm a frame, 4.7 % of the 5/3 cm a frame of
    # MOG2's history describes: the daemon's detector must count it so, not as a whole frame.
    cfg = parse_config({
        "belt": {"speed_cm_s": 7.0},
        "cameras": {"fps": 90.0, "distance_cm": 90.0, "px_per_cm": 12.0,
                    "anterior": {"source": "a.mp4"}, "posterior": {"source": "p.mp4"}},
        "learn": {"enabled": False},
    })
    pipeline = build_pipeline(cfg, None)
    bg = belt()
    for k in range(50):
        pipeline.process("anterior", Frame(k, k / 90.0, bg))
    seen = pipeline.cameras["anterior"].detector._seen
    assert seen == pytest.approx(50 * (7.0 / 90.0) / (cfg.detect.history_cm / cfg.detect.history))
