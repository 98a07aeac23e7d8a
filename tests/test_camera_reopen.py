"""A camera unplugged and plugged back, on a fake V4L2 path: the daemon keeps running, says which
camera is gone, reopens it by its stable name (even when it comes back as another /dev/videoN),
and labels resume — without calling "removed" for what passed while the camera was away.

No V4L2 device exists here. The fake keeps the real interface and errors: a /dev-like folder of
symlinks (video0, video2, by-id/..., by-path/...) to recorded footage; opening a missing link
raises what V4L2Source raises, and a link removed mid-stream ends the stream as an unplugged
camera does. Footage plays from the "world" time, as a live camera shows what is there now."""

from __future__ import annotations

import json
import logging
import os
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from daemon.config import load_config
from daemon.errors import SourceError
from daemon.events import EventWriter
from daemon.runtime.audit import AuditLog
from daemon.runtime.live import LiveDaemon
from daemon.runtime.pipeline import build_pipeline
from daemon.runtime.sd_notify import Notifier, socket_address
from daemon.sim.scenario import SimOptions, simulate
from daemon.sources.reopen import ReopeningCamera, stable_name
from daemon.sources.source import Frame, FrameSource, SourceStats, VideoFileSource
from tests.notify_listener import NotifyListener


class FakeV4L2(FrameSource):
    """Opens `path` (a link to a video) as a camera that shows the world at time.monotonic()."""

    def __init__(self, path: str, fps: float, world_t0: float) -> None:
        if not os.path.exists(path):
            raise SourceError(f"{path}: camera device not found")
        self.name = path
        self.fps = fps
        self.stats = SourceStats()
        self._video = VideoFileSource(os.path.realpath(path), fps)
        self._world_t0 = world_t0
        self.t0 = time.monotonic()

    def __iter__(self) -> Iterator[Frame]:
        index = 0
        for frame in self._video:
            due = self._world_t0 + frame.index / self.fps
            if due < time.monotonic() - 0.05:
                continue  # what the belt showed while this camera was not there
            if not os.path.exists(self.name):
                raise SourceError(f"{self.name}: camera stopped delivering frames (unplugged?)")
            time.sleep(max(0.0, due - time.monotonic()))
            self.stats.delivered += 1
            yield Frame(index, time.monotonic() - self.t0, frame.image)
            index += 1
        raise SourceError(f"{self.name}: camera stopped delivering frames (footage over)")

    def describe(self) -> str:
        return f"{self.name}: fake camera"

    def close(self) -> None:
        self._video.close()


class Dev:
    """A /dev stand-in: videoN nodes and by-id / by-path links to them."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.by_id = root / "v4l" / "by-id"
        self.by_path = root / "v4l" / "by-path"
        self.by_id.mkdir(parents=True)
        self.by_path.mkdir(parents=True)

    def plug(self, node: str, target: Path, by_id: str, by_path: str | None = None) -> Path:
        (self.root / node).symlink_to(target)
        (self.by_id / by_id).symlink_to(self.root / node)
        if by_path:
            (self.by_path / by_path).symlink_to(self.root / node)
        return self.root / node

    def unplug(self, node: str, by_id: str) -> None:
        (self.by_id / by_id).unlink()
        (self.root / node).unlink()

    @property
    def roots(self) -> tuple[str, str]:
        return (str(self.by_id), str(self.by_path))


def test_stable_name_prefers_by_id_then_by_path(tmp_path: Path) -> None:
    dev = Dev(tmp_path)
    target = tmp_path / "cam.bin"
    target.write_bytes(b"")
    video0 = dev.plug("video0", target, "usb-Logitech_C270_A1-video-index0", "pci-0:1.2-video0")
    assert stable_name(str(video0), dev.roots) == str(dev.by_id / "usb-Logitech_C270_A1-video-"
                                                                   "index0")
    (dev.by_id / "usb-Logitech_C270_A1-video-index0").unlink()  # no serial: no by-id link
    assert stable_name(str(video0), dev.roots) == str(dev.by_path / "pci-0:1.2-video0")
    assert stable_name(str(dev.by_path / "pci-0:1.2-video0"), dev.roots).endswith("video0")
    assert stable_name(str(tmp_path / "video9"), dev.roots) == str(tmp_path / "video9")


class Scripted(FrameSource):
    """A camera that delivers `frames` synthetic frames, then fails as an unplugged one does."""

    opened: list[str] = []

    def __init__(self, path: str, fps: float, frames: int, available: threading.Event) -> None:
        if not available.is_set():
            raise SourceError(f"{path}: camera device not found")
        Scripted.opened.append(path)
        self.name, self.fps, self.frames = path, fps, frames
        self.stats = SourceStats()
        self.t0 = time.monotonic()
        self._available = available

    def __iter__(self) -> Iterator[Frame]:
        for i in range(self.frames):
            time.sleep(1 / self.fps)
            yield Frame(i, time.monotonic() - self.t0, np.zeros((4, 4, 3), np.uint8))
        self._available.clear()
        raise SourceError(f"{self.name}: camera stopped delivering frames (unplugged?)")

    def describe(self) -> str:
        return self.name


def test_lost_camera_is_reopened_with_one_clock_and_counted_frames(caplog) -> None:
    available = threading.Event()
    available.set()
    Scripted.opened = []
    cam = ReopeningCamera("/dev/video-test", 100.0, camera="posterior", roots=(),
                          opener=lambda p, fps: Scripted(p, fps, 10, available),
                          backoff_min_s=0.05, backoff_max_s=0.2)
    caplog.set_level(logging.INFO, logger="vegbot.camera")
    frames: list[Frame] = []
    gone_seen = []

    def replug() -> None:
        while not cam.gone:
            time.sleep(0.01)
        gone_seen.append(cam.gone)
        time.sleep(0.5)  # unplugged for half a second: several failed reopen attempts
        available.set()

    threading.Thread(target=replug, daemon=True).start()
    for frame in cam:
        frames.append(frame)
        if len(frames) == 20:
            break
    cam.close()
    assert len(Scripted.opened) == 2 and cam.outages == 1
    assert gone_seen and "unplugged" in gone_seen[0].reason
    assert cam.gone is None  # delivering again
    ts = [f.t for f in frames]
    assert ts == sorted(ts) and ts[10] - ts[9] > 0.5  # one time base across the outage
    # The index goes on by the time the camera was away (about 50 frames at 100 fps).
    assert frames[9].index == 9 and frames[10].index - frames[9].index > 40
    events = [(r.CAMERA_EVENT, r.CAMERA) for r in caplog.records if hasattr(r, "CAMERA_EVENT")]
    assert events == [("gone", "posterior"), ("back", "posterior")]


def test_a_camera_that_flaps_before_its_first_frame_is_one_outage(caplog) -> None:
    """Opens, fails before delivering, opens again...: one outage, its clock from the first
    loss, one "gone" and one "back" line."""
    available = threading.Event()
    opens = 0

    def opener(path: str, fps: float) -> FrameSource:
        nonlocal opens
        opens += 1
        available.set()
        # The first open delivers 5 frames; the next three fail at once; then it delivers.
        return Scripted(path, fps, 0 if 2 <= opens <= 4 else 5, available)

    cam = ReopeningCamera("/dev/video-test", 100.0, camera="anterior", roots=(), opener=opener,
                          backoff_min_s=0.05, backoff_max_s=0.05)
    caplog.set_level(logging.INFO, logger="vegbot.camera")
    it = iter(cam)
    for _ in range(6):  # five frames, then the first one after the flapping
        next(it)
    cam.close()
    assert opens == 5 and cam.outages == 1 and cam.gone is None
    events = [r for r in caplog.records if hasattr(r, "CAMERA_EVENT")]
    assert [r.CAMERA_EVENT for r in events] == ["gone", "back"]
    # From the first loss over four backoff waits of 0.05 s, not from the last failed reopen.
    assert events[1].OUTAGE_S >= 0.19


def test_stop_interrupts_a_camera_waiting_to_be_reopened() -> None:
    available = threading.Event()
    available.set()
    cam = ReopeningCamera("/dev/video-test", 100.0, roots=(),
                          opener=lambda p, fps: Scripted(p, fps, 3, available),
                          backoff_min_s=0.05, backoff_max_s=5.0)
    it = iter(cam)
    for _ in range(3):
        next(it)
    threading.Timer(0.3, cam.interrupt).start()
    started = time.monotonic()
    assert list(it) == []  # gone, retrying, then interrupted: the iteration ends
    assert time.monotonic() - started < 2.0


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("reopen_clip")
    simulate(folder, SimOptions(minutes=0.33, seed=11, task=1))
    return folder


def test_daemon_rides_out_an_unplugged_posterior_camera(
    clip: Path, tmp_path: Path, monkeypatch, caplog
) -> None:
    dev = Dev(tmp_path / "dev")
    video0 = dev.plug("video0", clip / "anterior.mp4", "usb-cam-A-index0")
    video2 = dev.plug("video2", clip / "posterior.mp4", "usb-cam-P-index0")
    world_t0 = time.monotonic() + 0.5

    def opener(path: str, fps: float) -> FrameSource:
        return FakeV4L2(path, fps, world_t0)

    cfg = load_config(clip / "scene.toml")
    sources: dict[str, FrameSource] = {
        name: ReopeningCamera(str(node), cfg.cameras.fps, camera=name, opener=opener,
                              roots=dev.roots, backoff_min_s=0.2, backoff_max_s=1.0)
        for name, node in (("anterior", video0), ("posterior", video2))
    }
    notify = f"@vegbot-test-{uuid.uuid4().hex}"
    lst = NotifyListener(socket_address(notify))
    monkeypatch.setenv("WATCHDOG_USEC", "1000000")
    caplog.set_level(logging.INFO)
    audit = AuditLog(tmp_path / "audit.db")
    events = EventWriter(tmp_path / "events.jsonl")
    daemon = LiveDaemon(build_pipeline(cfg, None), sources, audit, events,
                        Notifier({"NOTIFY_SOCKET": notify}))
    stop = threading.Event()
    errors: list[BaseException] = []

    def run() -> None:
        try:
            daemon.run(stop)
        except BaseException as e:
            errors.append(e)

    thread = threading.Thread(target=run)
    started = time.monotonic()  # just before the daemon's t = 0
    thread.start()
    try:
        assert lst.wait_for("READY=1", 10.0)
        time.sleep(max(0.0, world_t0 + 7.0 - time.monotonic()))
        dev.unplug("video2", "usb-cam-P-index0")
        unplugged_at = time.monotonic()
        time.sleep(4.0)
        assert daemon.merger.gone() == ["posterior"] and thread.is_alive()
        status = daemon.status_line()
        assert "posterior camera gone" in status and "usb-cam-P-index0" in status, status
        # Back on another node, under the same by-id name.
        dev.plug("video4", clip / "posterior.mp4", "usb-cam-P-index0")
        replugged_at = time.monotonic()
        time.sleep(max(0.0, world_t0 + 19.0 - time.monotonic()))
    finally:
        stop.set()
        thread.join(30)
        audit.close()
        events.close()
        lst.close()
    assert not errors, errors
    posterior = sources["posterior"]
    assert isinstance(posterior, ReopeningCamera) and posterior.outages == 1
    # STATUS= said so while it lasted, and the watchdog kept being fed.
    gone_status = [t for t, v in lst.messages if v.startswith("STATUS=")
                   and "posterior camera gone" in v]
    assert gone_status and min(gone_status) < replugged_at
    pings = [t for t in lst.times("WATCHDOG=1") if unplugged_at < t < replugged_at]
    assert len(pings) >= 4  # every 0.5 s (WATCHDOG_USEC=1 s) over a 4 s outage
    logged = [(r.CAMERA_EVENT, r.DEVICE) for r in caplog.records if hasattr(r, "CAMERA_EVENT")]
    assert [e for e, _ in logged] == ["gone", "back"]
    assert all(d.endswith("by-id/usb-cam-P-index0") for _, d in logged)

    evs = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    labels = {e["track"]: e for e in evs if e["type"] == "label"}
    t_gone, t_back = unplugged_at - started, replugged_at - started
    assert any(e["t"] > t_back for e in labels.values()), "labels did not resume"
    # Objects whose pass under the posterior camera fell in the outage are left unlabelled,
    # never called "removed" (belt travel at the nominal speed: distance_cm / speed_cm_s).
    delay = cfg.cameras.distance_cm / cfg.belt.speed_cm_s
    seen: dict[int, list[float]] = {}
    for e in evs:
        if e["type"] == "detection" and e["camera"] == "anterior":
            seen.setdefault(e["track"], []).append(e["t"])
    hidden = [k for k, ts in seen.items()
              if t_gone + 0.3 < min(ts) + delay and max(ts) + delay < t_back - 0.3]
    overlapping = [k for k, ts in seen.items()
                   if min(ts) + delay < t_back + 0.3 and max(ts) + delay > t_gone - 0.3]
    assert len(hidden) >= 2, (hidden, t_gone, t_back)
    assert not [k for k in hidden if k in labels], [labels[k] for k in hidden if k in labels]
    assert not [k for k in overlapping if k in labels and labels[k]["removed"]]
    assert daemon.processor.pipe.observer.stats.blind >= len(hidden)
