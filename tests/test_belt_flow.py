"""The belt's travel from its own texture (daemon/vision/belt_flow.py): sub-pixel shifts of a
textured belt, what does not move, and what must give no sample at all."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from daemon.config import DetectConfig, TrackConfig
from daemon.runtime.pipeline import build_camera
from daemon.vision.belt import BeltMotion
from daemon.vision.belt_flow import CALIBRATE_EVERY, MIN_PAIRS, WARMUP, BeltFlow, band_of
from daemon.vision.track import TrackUpdate

FPS = 15.0
UP = 4  # the texture is drawn at 4x, so a shift of a quarter pixel is exact after the area mean
W, H = 160, 90


def _texture(seed: int, length: int, grain: float = 1.5) -> np.ndarray:
    """A belt's grain, UP times finer than the image, `length` image pixels long."""
    rng = np.random.default_rng(seed)
    hi = rng.normal(0.0, 1.0, (H * UP, length * UP)).astype(np.float32)
    hi = cv2.GaussianBlur(hi, (0, 0), grain * UP)
    return 100.0 + 12.0 * hi / hi.std()


def _frame(tex: np.ndarray, travel_px: float, axis: str = "+x",
           static: np.ndarray | None = None) -> np.ndarray:
    """The view of the belt once it has travelled travel_px (a multiple of 1/UP) along +x of
    the image (the texture moves right), turned for the other directions."""
    off = int(round(travel_px * UP))
    start = tex.shape[1] - W * UP - off  # content moves towards larger x as travel grows
    hi = tex[:, start : start + W * UP]
    img = cv2.resize(hi, (W, H), interpolation=cv2.INTER_AREA)
    if axis == "-x":
        img = img[:, ::-1]
    elif axis == "+y":
        img = np.ascontiguousarray(img.T)
    if static is not None:
        img = img + static
    return np.clip(img, 0, 255).astype(np.uint8)


def _speeds(flow: BeltFlow, frames: list[np.ndarray]) -> list[float | None]:
    out = []
    for k, f in enumerate(frames):
        flow.see(f, k / FPS)
        out.append(flow.measure())
    return out


@pytest.mark.parametrize("step_px", [3.25, 7.5, 12.75])
def test_a_textured_belt_gives_its_speed_to_a_fraction_of_a_pixel(step_px: float) -> None:
    tex = _texture(1, W + 40 * 13 + 10)  # 40 frames of 12.75 px at most
    flow = BeltFlow((0, 0, W, H), (1.0, 0.0), px_per_cm=3.0)
    got = _speeds(flow, [_frame(tex, k * step_px) for k in range(40)])
    true = step_px / 3.0 * FPS
    measured = [v for v in got[WARMUP + 1:] if v is not None]
    assert len(measured) == len(got) - WARMUP - 1  # every pair after the warm-up
    err_px = np.abs(np.asarray(measured) - true) * 3.0 / FPS
    assert np.median(err_px) < 0.05 and err_px.max() < 0.15


def test_what_does_not_move_is_not_the_belt() -> None:
    # Lamps brighter in the middle and a rail across the band, stronger than the belt's grain:
    # without the static picture subtracted, the peak at zero shift wins.
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    static = 40.0 * np.exp(-(((xx - W / 2) / 40.0) ** 2)) - 30.0
    static[40:46, :] += 60.0
    tex = _texture(2, W + 60 * 6 + 10)
    flow = BeltFlow((0, 0, W, H), (1.0, 0.0), px_per_cm=3.0)
    got = _speeds(flow, [_frame(tex, k * 5.5, static=static) for k in range(60)])
    true = 5.5 / 3.0 * FPS
    late = [v for v in got[WARMUP + 1:] if v is not None]
    assert len(late) == len(got) - WARMUP - 1
    assert np.median(np.abs(np.asarray(late) - true)) < 0.05 * 5.5 / 3.0 * FPS / 5.5


def test_a_stopped_belt_and_a_plain_belt_give_no_sample_never_a_stop() -> None:
    tex = _texture(3, W + 40 * 6 + 10)
    flow = BeltFlow((0, 0, W, H), (1.0, 0.0), px_per_cm=3.0)
    moving = [_frame(tex, k * 6.0) for k in range(40)]
    stopped = [moving[-1]] * 20
    got = _speeds(flow, moving + stopped)
    assert all(v is not None and v > 0 for v in got[WARMUP + 1:40])
    assert all(v is None for v in got[41:])
    plain = BeltFlow((0, 0, W, H), (1.0, 0.0), px_per_cm=3.0)
    rng = np.random.default_rng(4)
    # A plain belt: nothing but the sensor's noise, fresh in every frame.
    noise = [np.clip(100 + rng.normal(0, 2, (H, W)), 0, 255).astype(np.uint8) for _ in range(30)]
    assert all(v is None for v in _speeds(plain, noise))


def test_a_shift_too_small_to_believe_gives_no_sample_not_a_flank() -> None:
    # 0.25 px a frame (a slow belt at a high rate): the peak sits at zero shift, where nothing
    # is believed, and its flank one pixel off must not pass for it.
    tex = _texture(5, W + 60 * 3 + 10)
    flow = BeltFlow((0, 0, W, H), (1.0, 0.0), px_per_cm=3.0)
    got = _speeds(flow, [_frame(tex, k * 0.25) for k in range(60)])
    assert all(v is None for v in got)
    # The same belt at 3 px a frame is read: the refusal is the shift's, not the picture's.
    fast = BeltFlow((0, 0, W, H), (1.0, 0.0), px_per_cm=3.0)
    got = _speeds(fast, [_frame(tex, k * 3.0) for k in range(60)])
    assert sum(v is not None for v in got) == 60 - WARMUP  # every frame after the warm-up


@pytest.mark.parametrize(("direction", "axis"), [("-x", (-1.0, 0.0)), ("+y", (0.0, 1.0))])
def test_speed_is_along_the_direction_of_travel(direction: str, axis: tuple[float, float]) -> None:
    tex = _texture(6, W + 40 * 5 + 10)
    size = (W, H) if direction == "-x" else (H, W)
    flow = BeltFlow((0, 0, *size), axis, px_per_cm=3.0)
    got = _speeds(flow, [_frame(tex, k * 5.0, direction) for k in range(40)])
    measured = [v for v in got[WARMUP + 1:] if v is not None]
    assert len(measured) >= 18
    assert np.median(measured) == pytest.approx(5.0 / 3.0 * FPS, rel=0.01)


def test_band_of_a_region_of_interest() -> None:
    mask = np.zeros((120, 160), np.uint8)
    mask[15:105, 4:150] = 255
    assert band_of(mask) == (4, 15, 150, 105)
    mask[:] = 0
    mask[10:20, 10:100] = 255  # 10 px across: too little belt
    assert band_of(mask) is None


CALIBRATION = CALIBRATE_EVERY * MIN_PAIRS + 20  # frames of whole views that calibrate it


def _drive(speeds: list[float], whole_until: int, *, texture_flow: bool = True,
           scale: float = 1.0, after: str = "empty") -> tuple[BeltMotion, float, int]:
    """One camera of the pipeline over a textured belt moving at speeds[k] (cm/s on the belt
    plane, 6 px/cm) in frame k. Until whole_until the tracks' whole views measure it, in their
    own units: `scale` times the belt plane's (the tops of produce). After it the view is
    empty, or holds only cut blobs whose samples scatter as on the twin. Returns the belt, the
    true travel in the tracks' units, and how many frames the flow was asked to measure."""
    belt = BeltMotion(50.0)
    cam = build_camera("anterior", (2 * W, 2 * H), detect=DetectConfig(), track=TrackConfig(),
                       direction="+x", px_per_cm=6.0, roi=None, belt=belt,
                       texture_flow=texture_flow)
    rng = np.random.default_rng(9)
    tex = _texture(8, W + int(sum(speeds) / FPS * 3.0) + 20)
    travel_px, asked = 0.0, 0
    for k, v in enumerate(speeds):
        if k:
            travel_px += v / FPS * 3.0  # downscaled px: 3 px/cm
        t = k / FPS
        small = _frame(tex, round(travel_px * UP) / UP)
        cam.detector.detect(cv2.cvtColor(cv2.resize(small, (2 * W, 2 * H)), cv2.COLOR_GRAY2BGR))
        if k < whole_until:
            update = TrackUpdate(speed_samples=[scale * v], whole_views=True)
        elif after == "cut":  # as the tracker hands a cut blob's sample on (Tracker.update)
            cut = belt.coarse_sample(t, scale * v + float(rng.normal(0.0, 10.0)))
            update = TrackUpdate(speed_samples=[] if cut is None else [cut])
        else:
            update = TrackUpdate()
        before = 0 if cam.flow is None else cam.flow.measured + cam.flow.refused
        cam.measure_belt(belt, t, update)
        if cam.flow is not None:
            asked += cam.flow.measured + cam.flow.refused - before
    return belt, scale * travel_px / 3.0, asked


def test_an_empty_belt_keeps_the_odometer_measured_once_the_flow_is_calibrated() -> None:
    speeds = [50.0] * (CALIBRATION + 45)
    belt, true_cm, _ = _drive(speeds, CALIBRATION)
    last = (len(speeds) - 1) / FPS
    assert belt.measured_t == pytest.approx(last)
    assert belt.odometer(last) == pytest.approx(true_cm, abs=0.1)
    blind, _, _ = _drive(speeds, CALIBRATION, texture_flow=False)
    assert blind.measured_t == pytest.approx((CALIBRATION - 1) / FPS)  # nothing since
    early, _, _ = _drive([50.0] * 60, 15)  # objects seen too briefly to calibrate it
    assert early.measured_t == pytest.approx(14 / FPS)


def test_the_flow_counts_in_the_tracks_units() -> None:
    # Produce seen 10 % larger than the belt plane: the tracks read 55 where the texture moves
    # at 50, and the empty stretch is measured at 55, as the objects around it are.
    speeds = [50.0] * (CALIBRATION + 45)
    belt, true_cm, _ = _drive(speeds, CALIBRATION, scale=1.1)
    last = (len(speeds) - 1) / FPS
    assert belt.measured_t == pytest.approx(last)
    assert belt.odometer(last) == pytest.approx(true_cm, abs=0.1)
    assert belt.speed_cm_s == pytest.approx(55.0, rel=0.005)
    # A flow at half the tracks' speed follows something else: it never counts.
    apart, _, _ = _drive(speeds, CALIBRATION, scale=2.0)
    assert apart.measured_t == pytest.approx((CALIBRATION - 1) / FPS)


def test_the_flow_measures_the_frames_that_only_cut_blobs_saw() -> None:
    # Then the belt slows to 35 cm/s over 20 frames, seen only by cut blobs.
    speeds = [50.0] * CALIBRATION + list(np.linspace(50.0, 35.0, 20)) + [35.0] * 20
    belt, true_cm, asked = _drive(speeds, CALIBRATION, after="cut")
    # The 40 cut-only frames, and the calibration's 20 (one frame in ten from the warm-up on).
    assert asked == 40 + MIN_PAIRS
    blind, _, _ = _drive(speeds, CALIBRATION, after="cut", texture_flow=False)
    last = (len(speeds) - 1) / FPS
    error, blind_error = belt.odometer(last) - true_cm, blind.odometer(last) - true_cm
    print(f"odometer error after {true_cm:.1f} cm: {error:+.3f} cm with the flow, "
          f"{blind_error:+.3f} cm with cut blobs alone")
    assert abs(error) < 0.25  # 0.03 % of the travel: under a pixel (pooled across the belt)
    assert abs(blind_error) > 5 * abs(error)


def test_a_slow_start_and_a_restart_after_a_stop_read_the_belt_not_its_old_texture() -> None:
    # The static mean must hold neither the first frames' texture (a start at 1.5 px a frame)
    # nor the stopped belt's (a restart): either would peak as if it moved, inside BeltMotion's
    # tolerance of the truth.
    steps = [1.5] * 40 + [0.0] * 60 + [1.75] * 40
    travel = np.concatenate([[0.0], np.cumsum(steps[1:])])
    tex = _texture(10, W + int(travel[-1]) + 10)
    flow = BeltFlow((0, 0, W, H), (1.0, 0.0), px_per_cm=3.0)
    got = _speeds(flow, [_frame(tex, round(x * UP) / UP) for x in travel])
    for k, v in enumerate(got):
        if v is not None:
            assert v == pytest.approx(steps[k] / 3.0 * FPS, rel=0.05), (k, v)
    assert sum(v is not None for v in got[:40]) >= 15
    assert sum(v is not None for v in got[101:]) >= 35  # the restart is read at once


def test_a_belt_running_backwards_gives_no_sample() -> None:
    tex = _texture(11, W + 40 * 6 + 10)
    flow = BeltFlow((0, 0, W, H), (1.0, 0.0), px_per_cm=3.0)
    got = _speeds(flow, [_frame(tex, (40 - k) * 6.0) for k in range(40)])
    assert all(v is None for v in got)
