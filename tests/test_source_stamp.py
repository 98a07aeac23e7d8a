"""A live camera's frames carry the driver's buffer stamp when it is a capture moment on
CLOCK_MONOTONIC, and the grab time when it is not (daemon.sources.capture_stamp).

No webcam runs here. The fake stands where cv2.VideoCapture does inside the real V4L2Source:
grab() moves a fake monotonic clock to the moment grab() returns, and CAP_PROP_POS_MSEC gives
what OpenCV's V4L2 backend would report for that buffer (0 when the driver gives none)."""

from __future__ import annotations

import logging
from itertools import islice

import cv2
import numpy as np
import pytest

from daemon.sources.capture import clock_origin
from daemon.sources.capture_stamp import MAX_AGE_S, CaptureStamper
from daemon.sources.source import V4L2Source
from tests.synth import belt, disc

T0 = 5000.0  # the fake monotonic clock when the camera is opened
PERIOD = 1 / 30
LATENCY = 0.040  # how late grab() returns after the driver stamped the buffer


class FakeCapture:
    """What V4L2Source calls on a cv2.VideoCapture, replaying (grab_s, driver_ms) per frame."""

    def __init__(self, frames: list[tuple[float, float]]) -> None:
        self.frames = frames
        self.now = T0
        self.current = -1
        self.image = disc(belt(), 320, 240, 40)

    def clock(self) -> float:
        return self.now

    def isOpened(self) -> bool:  # noqa: N802 (OpenCV's name)
        return True

    def set(self, prop: int, value: float) -> bool:
        return True

    def get(self, prop: int) -> float:
        if prop == cv2.CAP_PROP_POS_MSEC:
            # OpenCV: 0 before the first frame is grabbed, then the buffer's stamp in ms.
            return 0.0 if self.current < 0 else self.frames[self.current][1]
        return {cv2.CAP_PROP_FRAME_WIDTH: 640.0, cv2.CAP_PROP_FRAME_HEIGHT: 480.0,
                cv2.CAP_PROP_FPS: 30.0}.get(prop, -1.0)

    def grab(self) -> bool:
        if self.current + 1 >= len(self.frames):
            return False
        self.current += 1
        self.now = self.frames[self.current][0]
        return True

    def retrieve(self) -> tuple[bool, np.ndarray]:
        return True, self.image

    def release(self) -> None:
        pass


def run(frames: list[tuple[float, float]], given: int | None = None
        ) -> tuple[V4L2Source, list[float]]:
    """The frames' stamps as time.monotonic() readings (source stamp + the source's origin, as
    daemon.sources.capture rebases them); given: how many frames come out (all, unless said)."""
    cap = FakeCapture(frames)
    src = V4L2Source("/dev/video0", 30.0, capture=cap, clock=cap.clock)
    want = len(frames) if given is None else given
    got = list(islice(src, want))  # the fake's end is a camera that stopped: never reached
    assert len(got) == want
    origin = clock_origin(src)
    assert origin == T0
    return src, [origin + f.t for f in got]


def grabs(n: int, start: float = T0 + 1.0) -> list[float]:
    return [start + i * PERIOD for i in range(n)]


def test_good_driver_stamps_are_the_frames_times():
    g = grabs(5)
    frames = [(t, (t - LATENCY) * 1000) for t in g]
    src, got = run(frames)
    assert got == pytest.approx([t - LATENCY for t in g], abs=1e-9)
    assert src.stats.stamp_refused == 0


def test_a_cameras_measured_latency_is_taken_off_every_stamp():
    # [cameras.X] latency_ms: the driver's stamp is that much after the exposure's middle. Every
    # frame moves back by it alike, whichever stamp it came with (the third has none from the
    # driver, so its grab time less the least delay), so the periods are kept.
    g = grabs(4)
    frames = [(t, (t - LATENCY) * 1000) for t in g]
    frames[2] = (g[2], 0.0)
    cap = FakeCapture(frames)
    src = V4L2Source("/dev/video0", 30.0, capture=cap, clock=cap.clock, latency_s=0.025)
    got = [T0 + f.t for f in islice(src, 4)]
    assert got == pytest.approx([t - LATENCY - 0.025 for t in g], abs=1e-9)
    assert "taken back 25 ms" in src.describe()


def test_the_daemon_opens_each_camera_with_its_configured_latency(monkeypatch):
    import daemon.runtime.live as live

    def fake_v4l2(device: str, fps: float, **kw: float) -> V4L2Source:
        cap = FakeCapture([(t, (t - LATENCY) * 1000) for t in grabs(2)])
        return V4L2Source(device, fps, capture=cap, clock=cap.clock, **kw)

    monkeypatch.setattr(live, "V4L2Source", fake_v4l2)
    cam = live.open_live_source("/dev/video0", 30.0, "anterior", None, 12.5)
    assert "taken back 12.5 ms" in cam.describe()
    cam.close()


def test_frames_that_waited_in_the_drivers_queue_keep_their_capture_times():
    # The capture thread lagged: three buffers were already filled, 1/30 s apart, and grab()
    # hands them out 1 ms apart. Their times are when they were captured, not when dequeued.
    captured = [T0 + 1.0 + i * PERIOD for i in range(3)]
    grab_at = [captured[-1] + 0.030 + i * 0.001 for i in range(3)]
    src, got = run([(g, c * 1000) for g, c in zip(grab_at, captured, strict=True)])
    assert got == pytest.approx(captured, abs=1e-9)
    assert np.diff(got) == pytest.approx([PERIOD, PERIOD], abs=1e-9)


@pytest.mark.parametrize(
    "driver_ms, why",
    [
        (lambda g: 0.0, "no stamp"),  # OpenCV before the first frame; a driver that gives none
        (lambda g: float("nan"), "no stamp"),
        (lambda g: (g + 0.005) * 1000, "after grab"),  # in the future: not this clock
        (lambda g: (g - MAX_AGE_S - 0.5) * 1000, "before grab"),  # stale
        (lambda g: 1.76e12 + g * 1000, "after grab"),  # CLOCK_REALTIME (uvcvideo clock=realtime)
    ],
)
def test_an_implausible_driver_stamp_falls_back_to_the_grab_time(driver_ms, why, caplog):
    g = grabs(4)
    with caplog.at_level(logging.INFO, logger="vegbot.source"):
        src, got = run([(t, driver_ms(t)) for t in g])
    assert got == pytest.approx(g, abs=1e-9)
    assert src.stats.stamp_refused == 4
    said = [r for r in caplog.records if getattr(r, "FRAME_STAMP", None)]
    assert len(said) == 1 and said[0].FRAME_STAMP == "grab" and why in said[0].getMessage()
    assert said[0].levelno == logging.WARNING


def test_a_stamp_not_after_the_last_frames_is_refused_and_times_strictly_increase():
    g = grabs(5)
    d = [g[0] - LATENCY, g[1] - LATENCY, g[1] - LATENCY, g[1] - LATENCY - 0.010, g[4] - LATENCY]
    src, got = run([(t, s * 1000) for t, s in zip(g, d, strict=True)])
    # The repeated and the earlier stamp are no capture moments of their frames: their grab
    # time less the least delay seen (40 ms), on the driver's footing like their neighbours.
    assert got == pytest.approx([d[0], d[1], g[2] - LATENCY, g[3] - LATENCY, d[4]], abs=1e-9)
    assert all(b > a for a, b in zip(got, got[1:], strict=False))
    assert src.stats.stamp_refused == 2


def test_a_refused_frame_amid_driver_stamps_keeps_the_period_and_the_least_delay():
    # Delays 40, 60 (a frame that waited), 45 ms, then the driver gives none for a frame: it is
    # put at its grab less 40 ms, so the belt's ticks stay a period long; grab time alone would
    # make them 73 and -7 ms here (the next stamp would come before it).
    g = grabs(5)
    delays = [0.040, 0.060, 0.045, None, 0.040]
    d = [0.0 if x is None else (t - x) * 1000 for t, x in zip(g, delays, strict=True)]
    src, got = run(list(zip(g, d, strict=True)))
    assert got == pytest.approx([g[0] - 0.04, g[1] - 0.06, g[2] - 0.045, g[3] - 0.04,
                                 g[4] - 0.04], abs=1e-9)
    assert src.stats.stamp_refused == 1


def test_a_camera_whose_first_stamps_are_missing_takes_the_drivers_when_they_come():
    g = grabs(4)
    late = 0.020  # under a period: the first driver stamp comes after the last grab stamp
    d = [0.0, 0.0, (g[2] - late) * 1000, (g[3] - late) * 1000]
    src, got = run(list(zip(g, d, strict=True)))
    assert got == pytest.approx([g[0], g[1], g[2] - late, g[3] - late], abs=1e-9)
    assert src.stats.stamp_refused == 2


def test_a_camera_later_than_a_period_whose_first_stamps_are_missing_still_takes_the_drivers():
    # 40 ms late at 30 fps: the first driver stamp comes before the grab time the frame before
    # it was given. That one frame is not given (its time would not come after the last); every
    # later one is the driver's. Judged against the last grab-time stamp, all 60 were refused.
    g = grabs(60)
    d = [0.0, 0.0] + [(t - LATENCY) * 1000 for t in g[2:]]
    src, got = run(list(zip(g, d, strict=True)), given=59)
    assert got == pytest.approx([g[0], g[1]] + [t - LATENCY for t in g[3:]], abs=1e-9)
    assert src.stats.stamp_refused == 2
    assert src.stats.rejected_by == {"stamp": 1}
    assert np.all(np.diff(got) > 0)


def test_which_stamp_is_used_is_said_at_start_and_at_the_first_change_only(caplog):
    g = grabs(9)
    ok = [(t - LATENCY) * 1000 for t in g]
    d = ok[:3] + [0.0, 0.0, 0.0] + ok[6:7] + [0.0] + ok[8:]
    with caplog.at_level(logging.INFO, logger="vegbot.source"):
        src, got = run(list(zip(g, d, strict=True)))
    assert got == pytest.approx([t - LATENCY for t in g], abs=1e-9)
    assert src.stats.stamp_refused == 4
    said = [r for r in caplog.records if hasattr(r, "FRAME_STAMP")]
    assert [(r.FRAME_STAMP, r.DEVICE) for r in said] == [("driver", "/dev/video0"),
                                                         ("grab", "/dev/video0")]
    assert "40.0 ms before grab returned" in said[0].getMessage()
    assert "no stamp" in said[1].getMessage() and "40.0 ms" in said[1].getMessage()


def test_the_stamper_alone_reports_why():
    s = CaptureStamper("cam")
    assert s.stamp(10.0, 9960.0) == (9.96, None)
    t, why = s.stamp(10.1, 10100.5)
    assert t == pytest.approx(10.06) and why is not None and "after grab" in why
    assert s.using == "grab" and s.least_delay == pytest.approx(0.04)
