"""A camera's stamp latency from a light on a coil (daemon/sources/latency.py, `vegbot latency`).

The end-to-end test runs the real command's measuring loop against a real pymodbus server (the
simulated I/O module) driven by the real writer; the one fake is the webcam, standing where
cv2.VideoCapture does inside the real V4L2Source: it exposes each frame over a known interval,
stamps it a known latency after the exposure's middle, and shows the light as bright as the
share of that interval the module's coil was on (by the module's own edge log)."""

from __future__ import annotations

import random
import threading
import time

import cv2
import numpy as np
import pytest

from daemon.cli import main
from daemon.cli.latency import _LightWatcher, measure_latency
from daemon.errors import ConfigError, DataError, DeviceUnavailable
from daemon.sources.latency import estimate_latency
from daemon.sources.source import V4L2Source
from firmware_io.config import parse_io_config
from firmware_io.outputs import open_outputs
from tests.test_source_stamp import FakeCapture

DARK, BRIGHT = 40.0, 200.0


def on_share(edges: list[tuple[float, bool]], a: float, b: float) -> float:
    """Share of [a, b] (b > a, or a point when equal) during which the light was on."""
    state, t_prev, on_time = False, -np.inf, 0.0
    for t, on in edges + [(np.inf, False)]:
        lo, hi = max(t_prev, a), min(t, b)
        if state and hi > lo:
            on_time += hi - lo
        if a == b and t_prev <= a < t:
            return 1.0 if state else 0.0
        state, t_prev = on, t
    return on_time / (b - a) if b > a else 0.0


def synthetic(latency: float, exposure: float, fps: float = 30.0, pulses: int = 30,
              seed: int = 1, noise: float = 1.0):
    rng = random.Random(seed)
    edges, t = [], 1.0
    for _ in range(pulses):
        edges += [(t, True), (t + 0.12, False)]
        t += 0.3 + rng.uniform(0, 1 / fps)
    frames = []
    s = 0.5 + rng.uniform(0, 1 / fps)
    while s < t + 0.3:
        mid = s - latency
        share = on_share(edges, mid - exposure / 2, mid + exposure / 2)
        frames.append((s, DARK + (BRIGHT - DARK) * share + rng.gauss(0, noise)))
        s += 1 / fps
    return edges, frames


def test_a_step_light_is_timed_finer_than_a_frame_period():
    # A very short exposure: each frame sees the light fully on or off, no ramp to fit.
    edges, frames = synthetic(latency=0.037, exposure=0.0)
    est = estimate_latency(edges, frames)
    assert est.exposure_ms is None
    assert est.resolution_ms < 5.0  # 60 edges at random phases of a 33 ms period
    assert abs(est.latency_ms - 37.0) <= est.resolution_ms / 2 + 1e-6


def test_a_long_exposure_is_fitted_on_its_ramp():
    edges, frames = synthetic(latency=0.0285, exposure=0.012)
    est = estimate_latency(edges, frames)
    assert est.exposure_ms == pytest.approx(12.0, abs=0.5)
    assert est.latency_ms == pytest.approx(28.5, abs=0.3)


def test_a_negative_latency_hardware_stamps_at_the_exposures_start():
    edges, frames = synthetic(latency=-0.004, exposure=0.008)
    assert estimate_latency(edges, frames).latency_ms == pytest.approx(-4.0, abs=0.3)


def test_a_latency_beyond_half_the_lights_on_time_is_refused():
    # Frames are judged against the nearest edge: a latency near half the gap between edges
    # (on 120 ms) would be measured against the wrong one.
    edges, frames = synthetic(latency=0.055, exposure=0.0)
    with pytest.raises(DataError, match="longer --on-ms"):
        estimate_latency(edges, frames)


def test_no_light_in_the_box_is_said():
    edges, frames = synthetic(latency=0.03, exposure=0.0)
    flat = [(s, DARK + random.Random(int(s * 1e4)).gauss(0, 1.0)) for s, _ in frames]
    with pytest.raises(DataError, match="in the camera's view and inside --roi"):
        estimate_latency(edges, flat)


def test_a_light_that_is_not_the_coils_is_refused():
    edges, frames = synthetic(latency=0.03, exposure=0.0)
    rng = random.Random(5)
    other = [(s, rng.choice((DARK, BRIGHT))) for s, _ in frames]
    with pytest.raises(DataError, match="do not follow the coil"):
        estimate_latency(edges, other)


class LedCamera(FakeCapture):
    """cv2.VideoCapture as V4L2Source uses it: frames on the real clock, `period` apart, each
    exposed `exposure` long and stamped `latency` after its exposure's middle; the light (the box
    BOX) as bright as the share of the exposure the module's coil was on."""

    BOX = (100, 60, 120, 80)

    def __init__(self, device, coil: int, latency: float, exposure: float, period: float):
        self.device, self.coil = device, coil
        self.latency, self.exposure, self.period = latency, exposure, period
        self.next_stamp = time.monotonic() + period
        self.stamp = 0.0
        self.noise = np.random.default_rng(3)

    def get(self, prop: int) -> float:
        if prop == cv2.CAP_PROP_POS_MSEC:
            return self.stamp * 1000.0
        return {cv2.CAP_PROP_FRAME_WIDTH: 160.0, cv2.CAP_PROP_FRAME_HEIGHT: 120.0,
                cv2.CAP_PROP_FPS: 1 / self.period}.get(prop, -1.0)

    def grab(self) -> bool:
        self.stamp = self.next_stamp
        self.next_stamp += self.period
        time.sleep(max(0.0, self.stamp + 0.003 - time.monotonic()))  # the USB transfer
        return True

    def retrieve(self) -> tuple[bool, np.ndarray]:
        edges = [(t, on) for t, c, on in self.device.edges() if c == self.coil]
        mid = self.stamp - self.latency
        share = on_share(edges, mid - self.exposure / 2, mid + self.exposure / 2)
        image = np.full((120, 160, 3), 90, np.float32)
        x0, y0, x1, y1 = self.BOX
        image[y0:y1, x0:x1] = DARK + (BRIGHT - DARK) * share
        image += self.noise.normal(0, 2.0, image.shape)
        return True, np.clip(image, 0, 255).astype(np.uint8)


def test_the_command_measures_a_cameras_latency_through_a_real_module():
    # The writer in its own process, as the daemon runs it: the fake camera's and the
    # watcher's threads do not hold it up. A slow answer on a loaded machine is no failure of
    # the clock being measured.
    io = parse_io_config({"backend": "sim", "timeout_ms": 500})
    outputs = open_outputs(io)
    try:
        device = outputs.device
        coil = io.lanes[2]
        cap = LedCamera(device, coil, latency=0.031, exposure=0.006, period=1 / 60)
        source = V4L2Source("/dev/video0", 60.0, capture=cap)
        watcher = _LightWatcher(source, LedCamera.BOX)
        est, planned = measure_latency(watcher, outputs, 2, edges=24, on_s=0.1, fps=60.0)
        seen = [(t, on) for t, c, on in device.edges() if c == coil]
    finally:
        outputs.close()
    assert [on for _, on in seen] == [on for _, on in planned]  # each edge reached the module
    # What the command measures is stamp minus the edge as the writer aimed it: the camera's
    # latency plus however late the writer's edges reached the module (the fake camera sees
    # the module's real edges): 0.2-1 ms each on a quiet loopback, more and edge by edge on a
    # loaded machine. The estimate is the camera's 31 ms plus the edges' typical lateness, to
    # its resolution and the spread of that lateness between edges.
    late = sorted((s - p) * 1000 for (s, _), (p, _) in zip(seen, planned, strict=True))
    spread = late[int(0.9 * len(late))] - late[int(0.1 * len(late))]
    typical = late[len(late) // 2]
    assert abs(est.latency_ms - (31.0 + typical)) <= est.resolution_ms + 1.0 + spread, (est, late)
    assert est.edges == 24
    # (The exposure is checked on synthetic frames above: here the edges' spread of lateness
    # widens the ramp, and a loaded machine leaves too few straddling frames to fit.)


def test_a_box_outside_the_image_fires_no_pulse():
    io = parse_io_config({"backend": "sim", "writer": "thread", "timeout_ms": 500})
    outputs = open_outputs(io)
    try:
        cap = LedCamera(outputs.device, io.lanes[0], latency=0.03, exposure=0.0, period=1 / 60)
        watcher = _LightWatcher(V4L2Source("/dev/video0", 60.0, capture=cap), (500, 500, 510, 510))
        with pytest.raises(ConfigError, match="outside the 160x120 image"):
            measure_latency(watcher, outputs, 0, edges=10, on_s=0.1, fps=60.0)
        time.sleep(1.2)  # past when the first pulse would have been due
        assert not [e for e in outputs.device.edges() if e[2]]
    finally:
        outputs.close()


def test_a_module_that_stops_answering_ends_the_measurement_naming_it():
    io = parse_io_config({"backend": "sim", "writer": "thread", "timeout_ms": 50})
    outputs = open_outputs(io)
    try:
        device = outputs.device
        cap = LedCamera(device, io.lanes[0], latency=0.03, exposure=0.0, period=1 / 60)
        watcher = _LightWatcher(V4L2Source("/dev/video0", 60.0, capture=cap), LedCamera.BOX)
        threading.Timer(1.5, device.go_silent).start()  # after the first pulse or two
        with pytest.raises(DeviceUnavailable, match="lost the module") as e:
            measure_latency(watcher, outputs, 0, edges=20, on_s=0.1, fps=60.0,
                            target=io.target())
        assert str(e.value).startswith(io.target())
        assert e.value.exit_code == 69
    finally:
        outputs.close()


def write_scene(tmp_path, camera_source: str, io: str = "") -> str:
    p = tmp_path / "scene.toml"
    p.write_text(f"""
[cameras]
distance_cm = 90.0
px_per_cm = 5.0
[cameras.anterior]
source = "{camera_source}"
[cameras.posterior]
source = "/dev/video2"
[belt]
{io}
""")
    return str(p)


def test_the_command_refuses_a_recording_and_a_dry_run_module(tmp_path, capsys):
    io = '[io]\nbackend = "sim"'
    args = ["--camera", "anterior", "--lane", "0", "--roi", "0,0,10,10"]
    assert main(["latency", "--config", write_scene(tmp_path, "a.mp4", io), *args]) == 78
    assert "is no camera" in capsys.readouterr().err
    assert main(["latency", "--config", write_scene(tmp_path, "/dev/video0"), *args]) == 78
    assert "dry-run backend drives no coil" in capsys.readouterr().err
    bad = ["--camera", "anterior", "--lane", "0", "--roi", "10,0,5,10"]
    assert main(["latency", "--config", write_scene(tmp_path, "/dev/video0", io), *bad]) == 78
    assert "needs 0 <= X0 < X1" in capsys.readouterr().err
    # Pulses the writer would cut short (duty cap) end at no planned edge: refused up front.
    tight = io + "\nmax_duty = 0.3"
    args = ["--camera", "anterior", "--lane", "0", "--roi", "0,0,10,10"]
    assert main(["latency", "--config", write_scene(tmp_path, "/dev/video0", tight), *args]) == 78
    assert "over io.max_duty (0.3)" in capsys.readouterr().err
    nan = [*args, "--on-ms", "nan"]
    assert main(["latency", "--config", write_scene(tmp_path, "/dev/video0", io), *nan]) == 78
