"""The belt's travel from its own texture (daemon/vision/belt_flow.py): sub-pixel shifts of a
textured belt, what does not move, and what must give no sample at all."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from daemon.config import DetectConfig, TrackConfig
from daemon.runtime.pipeline import build_camera
from daemon.vision.belt import BeltMotion
from daemon.vision.belt_flow import BeltFlow, band_of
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
    tex = _texture(1, W + 40 * 13 + 10)
    flow = BeltFlow((0, 0, W, H), (1.0, 0.0), px_per_cm=3.0)
    got = _speeds(flow, [_frame(tex, k * step_px) for k in range(40)])
    true = step_px / 3.0 * FPS
    measured = [v for v in got[2:] if v is not None]
    assert len(measured) == len(got) - 2  # every pair after the first two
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
    late = [v for v in got[10:] if v is not None]
    assert len(late) >= 45
    assert np.median(np.abs(np.asarray(late) - true)) < 0.05 * 5.5 / 3.0 * FPS / 5.5


def test_a_stopped_belt_and_a_plain_belt_give_no_sample_never_a_stop() -> None:
    tex = _texture(3, W + 20 * 6 + 10)
    flow = BeltFlow((0, 0, W, H), (1.0, 0.0), px_per_cm=3.0)
    moving = [_frame(tex, k * 6.0) for k in range(20)]
    stopped = [moving[-1]] * 20
    got = _speeds(flow, moving + stopped)
    assert all(v is not None and v > 0 for v in got[2:20])
    assert all(v is None for v in got[21:])
    plain = BeltFlow((0, 0, W, H), (1.0, 0.0), px_per_cm=3.0)
    rng = np.random.default_rng(4)
    # A plain belt: nothing but the sensor's noise, fresh in every frame.
    noise = [np.clip(100 + rng.normal(0, 2, (H, W)), 0, 255).astype(np.uint8) for _ in range(30)]
    assert all(v is None for v in _speeds(plain, noise))


def test_a_shift_too_small_to_believe_gives_no_sample_not_a_flank() -> None:
    # 0.25 px a frame (a slow belt at a high rate): the peak sits at zero shift, where nothing
    # is believed, and its flank one pixel off must not pass for it.
    tex = _texture(5, W + 80)
    flow = BeltFlow((0, 0, W, H), (1.0, 0.0), px_per_cm=3.0)
    got = _speeds(flow, [_frame(tex, k * 0.25) for k in range(60)])
    assert all(v is None for v in got)


@pytest.mark.parametrize(("direction", "axis"), [("-x", (-1.0, 0.0)), ("+y", (0.0, 1.0))])
def test_speed_is_along_the_direction_of_travel(direction: str, axis: tuple[float, float]) -> None:
    tex = _texture(6, W + 30 * 5 + 10)
    size = (W, H) if direction == "-x" else (H, W)
    flow = BeltFlow((0, 0, *size), axis, px_per_cm=3.0)
    got = _speeds(flow, [_frame(tex, k * 5.0, direction) for k in range(30)])
    measured = [v for v in got[2:] if v is not None]
    assert len(measured) >= 25
    assert np.median(measured) == pytest.approx(5.0 / 3.0 * FPS, rel=0.01)


def test_band_of_a_region_of_interest() -> None:
    mask = np.zeros((120, 160), np.uint8)
    mask[15:105, 4:150] = 255
    assert band_of(mask) == (4, 15, 150, 105)
    mask[:] = 0
    mask[10:20, 10:100] = 255  # 10 px across: too little belt
    assert band_of(mask) is None


def _camera_over_an_empty_belt(texture_flow: bool) -> tuple[BeltMotion, float]:
    """An empty textured belt at 50 cm/s, seen by one camera of the pipeline for 3 s."""
    ppc = 6.0
    belt = BeltMotion(50.0)
    cam = build_camera("anterior", (2 * W, 2 * H), detect=DetectConfig(), track=TrackConfig(),
                       direction="+x", px_per_cm=ppc, roi=None, belt=belt,
                       texture_flow=texture_flow)
    step = 50.0 / FPS * ppc / 2  # downscaled pixels a frame: 10
    tex = _texture(7, W + int(45 * step) + 10)
    for k in range(45):
        small = _frame(tex, k * step)
        image = cv2.cvtColor(cv2.resize(small, (2 * W, 2 * H), interpolation=cv2.INTER_LINEAR),
                             cv2.COLOR_GRAY2BGR)
        t = k / FPS
        blobs = cam.detector.detect(image)
        cam.measure_belt(belt, t, cam.tracker.update(k, t, blobs))
    return belt, 44 / FPS


def test_an_empty_belt_keeps_the_odometer_measured() -> None:
    belt, last = _camera_over_an_empty_belt(texture_flow=True)
    assert belt.measured_t == pytest.approx(last)
    assert belt.odometer(last) == pytest.approx(50.0 * last, rel=0.01)
    blind, _ = _camera_over_an_empty_belt(texture_flow=False)
    assert blind.measured_t is None  # without it, nothing measured the empty belt


def _ramp_seen_by_cut_blobs(texture_flow: bool) -> tuple[float, float, int, int]:
    """Whole views at 50 cm/s for 10 frames, then 40 frames in which only cut blobs are in view
    (their samples scatter, as on the twin) while the belt slows to 35 cm/s. Returns the
    odometer's error at the end (cm), the true travel, and how many frames the flow was asked
    to measure, of how many it saw."""
    belt = BeltMotion(50.0)
    cam = build_camera("anterior", (2 * W, 2 * H), detect=DetectConfig(), track=TrackConfig(),
                       direction="+x", px_per_cm=6.0, roi=None, belt=belt,
                       texture_flow=texture_flow)
    rng = np.random.default_rng(9)
    speeds = [50.0] * 10 + list(np.linspace(50.0, 35.0, 20)) + [35.0] * 20
    tex = _texture(8, W + int(sum(speeds) / FPS * 3.0) + 20)
    travel_px, asked = 0.0, 0
    for k, v in enumerate(speeds):
        if k:
            travel_px += v / FPS * 3.0  # downscaled px: 3 px/cm
        t = k / FPS
        cam.detector.grey = _frame(tex, round(travel_px * UP) / UP)  # what detect leaves
        whole = k < 10
        if whole:
            update = TrackUpdate(speed_samples=[v], whole_views=True)
        else:  # as the tracker hands a cut blob's sample on (Tracker.update)
            cut = belt.coarse_sample(t, v + float(rng.normal(0.0, 10.0)))
            update = TrackUpdate(speed_samples=[] if cut is None else [cut])
        seen = 0 if cam.flow is None else cam.flow.measured + cam.flow.refused
        cam.measure_belt(belt, t, update)
        if cam.flow is not None:
            asked += cam.flow.measured + cam.flow.refused - seen
    true_cm = travel_px / 3.0
    return belt.odometer(t) - true_cm, true_cm, asked, len(speeds)


def test_the_flow_measures_the_frames_that_only_cut_blobs_saw() -> None:
    error, true_cm, asked, frames = _ramp_seen_by_cut_blobs(texture_flow=True)
    assert asked == frames - 10  # not in the frames whole views measured
    blind, _, _, _ = _ramp_seen_by_cut_blobs(texture_flow=False)
    print(f"odometer error after {true_cm:.1f} cm: {error:+.3f} cm with the flow, "
          f"{blind:+.3f} cm with cut blobs alone")
    assert abs(error) < 0.1
    assert abs(blind) > 5 * abs(error)
