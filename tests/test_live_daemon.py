"""`vegbot run` end to end, as systemd runs it: a subprocess on simulated footage played at camera
pace, talking sd_notify to a socket this test binds, writing the audit log in a temp state dir."""

from __future__ import annotations

import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from daemon.config import load_config
from daemon.errors import SourceError
from daemon.events import EventWriter
from daemon.runtime.audit import AuditLog
from daemon.runtime.live import LiveDaemon
from daemon.runtime.pipeline import build_pipeline
from daemon.runtime.sd_notify import Notifier, socket_address
from daemon.sim.scenario import SimOptions, simulate
from daemon.sources.paced import PacedFileSource
from daemon.sources.source import Frame, FrameSource
from firmware_io.simdevice import SimIoDevice
from tests.notify_listener import NotifyListener

REPO = Path(__file__).resolve().parents[1]
STATUS = re.compile(
    r"^(?:stopping: )?(\d+\.\d) frames/s, (\d+) objects, (\d+) labels \((\d+) removed\), "
    r"(\d+) dropped; learner step (\d+) \((\d+) skipped\), model (\d+)$"
)


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 s of simulated belt: labels start about 4 s in."""
    folder = tmp_path_factory.mktemp("live_clip")
    simulate(folder, SimOptions(minutes=0.33, seed=11, task=1))
    return folder


@pytest.fixture
def listener() -> Iterator[tuple[str, NotifyListener]]:
    name = f"@vegbot-test-{uuid.uuid4().hex}"  # abstract: nothing to clean up on disk
    lst = NotifyListener(socket_address(name))
    yield name, lst
    lst.close()


def _env(notify: str | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in _SYSTEMD_VARS}
    if notify:
        env.update(NOTIFY_SOCKET=notify, WATCHDOG_USEC="1000000")  # a ping every 0.5 s
    return env


_SYSTEMD_VARS = (
    "NOTIFY_SOCKET",
    "WATCHDOG_USEC",
    "WATCHDOG_PID",
    "INVOCATION_ID",
    "JOURNAL_STREAM",
)


def _start(config: Path, state: Path, notify: str | None, *extra: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "daemon", "run", "--config", str(config)]
    cmd += ["--state-dir", str(state), *extra]
    return subprocess.Popen(
        cmd, cwd=REPO, env=_env(notify), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _labels_in_status(lst: NotifyListener) -> int:
    counts = [int(m.group(3)) for v in lst.values("STATUS") if (m := STATUS.match(v))]
    return max(counts, default=0)


def _wait(cond: object, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():  # type: ignore[operator]
            return True
        time.sleep(0.05)
    return False


def _with_io(clip: Path, dev: SimIoDevice) -> Path:
    """The clip's scene with an [io] table naming a real Modbus TCP module (simulated, on
    loopback). Written beside the clip so that its relative camera sources still resolve."""
    host, port = dev.tcp_address
    config = clip / f"scene-io-{port}.toml"
    io = f'[io]\nbackend = "tcp"\nhost = "{host}"\nport = {port}\nlanes = [0, 1, 2, 3]\n'
    config.write_text((clip / "scene.toml").read_text() + "\n" + io)
    return config


def test_lifecycle_ready_watchdog_status_stop(clip: Path, tmp_path: Path, listener) -> None:
    name, lst = listener
    events = tmp_path / "events.jsonl"
    with SimIoDevice().start() as module:
        proc = _start(_with_io(clip, module), tmp_path / "state", name, "--events", str(events))
        try:
            assert lst.wait_for("READY=1", 20.0), proc.stderr and proc.poll()
            ready_at = lst.times("READY=1")[0]
            assert _wait(lambda: _labels_in_status(lst) >= 3, 15.0), lst.values("STATUS")
            proc.send_signal(signal.SIGTERM)
            out, err = proc.communicate(timeout=15)
        finally:
            proc.kill()
        switched = module.edges()
    assert proc.returncode == 0, err
    assert lst.times("STOPPING=1"), lst.messages

    pings = [t for t in lst.times("WATCHDOG=1") if t >= ready_at]
    assert len(pings) >= 6
    stop_at = lst.times("STOPPING=1")[0]
    gaps = [b - a for a, b in zip([ready_at, *pings], [*pings, stop_at], strict=True)]
    assert max(gaps) < 1.0, gaps  # WATCHDOG_USEC: systemd would have killed us

    statuses = lst.values("STATUS")
    parsed = [STATUS.match(s) for s in statuses]
    assert all(parsed), statuses
    assert max(float(m.group(1)) for m in parsed if m) > 30.0  # two cameras at 30 fps

    labels = [e for e in map(json.loads, events.read_text().splitlines()) if e["type"] == "label"]
    con = sqlite3.connect(tmp_path / "state" / "audit.db")
    rows = con.execute(
        "SELECT track, removed, label_frame, posterior_track, first_t, prediction, model_version,"
        " fired FROM objects ORDER BY id"
    ).fetchall()
    assert len(labels) >= 3
    assert [(r[0], bool(r[1]), r[2], r[3]) for r in rows] == [
        (e["track"], e["removed"], e["frame"], e["posterior_track"]) for e in labels
    ]
    assert all(r[4] is not None for r in rows)
    # Observe mode: with a jet module configured and labels being made, no coil was switched,
    # and no audit row says a jet fired.
    assert switched == [], switched
    assert [r[7] for r in rows] == [None] * len(rows)
    # A prediction is recorded with the model that made it, or neither before the first model.
    assert all((r[5] is None) == (r[6] is None) for r in rows)
    assert all(r[5] is None or 0.0 <= r[5] <= 1.0 for r in rows)
    steps = [int(m.group(6)) for s in statuses if (m := STATUS.match(s))]
    assert max(steps) > 0  # the learner process trained while the cameras ran
    assert f"{len(labels)} labels" in err  # the summary line on the log (stderr here)


def test_kill_9_mid_run_leaves_a_readable_db(clip: Path, tmp_path: Path) -> None:
    db = tmp_path / "state" / "audit.db"
    proc = _start(clip / "scene.toml", tmp_path / "state", None)

    def rows() -> int:
        try:
            ro = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
            try:
                return int(ro.execute("SELECT count(*) FROM objects").fetchone()[0])
            finally:
                ro.close()
        except sqlite3.Error:
            return 0

    try:
        assert _wait(lambda: rows() >= 2, 25.0)
    finally:
        proc.kill()  # SIGKILL: no flush, no close
        proc.communicate(timeout=10)
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert con.execute("SELECT count(*) FROM objects").fetchone()[0] >= 2


def test_bad_config_exits_78_with_one_line_and_no_ready(tmp_path: Path, listener) -> None:
    name, lst = listener
    bad = tmp_path / "bad.toml"
    bad.write_text("[belt]\nspeed_cm_s = 50.0\nsped = 3\n[cameras]\ndistance_cm = 90.0\n")
    proc = _start(bad, tmp_path / "state", name)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 78
    assert len(err.strip().splitlines()) == 1 and "sped" in err, err
    assert not lst.times("READY=1")
    assert not (tmp_path / "state").exists()  # nothing opened before the config was good


def test_missing_camera_device_is_named(clip: Path, tmp_path: Path, listener) -> None:
    name, lst = listener
    text = (clip / "scene.toml").read_text()
    text = text.replace('source = "anterior.mp4"', 'source = "/dev/video-vegbot-test"')
    (tmp_path / "scene.toml").write_text(text.replace("posterior.mp4", str(clip / "posterior.mp4")))
    proc = _start(tmp_path / "scene.toml", tmp_path / "state", name)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == SourceError.exit_code != 0
    assert err.strip().splitlines() == ["vegbot: /dev/video-vegbot-test: camera device not found"]
    assert not lst.times("READY=1")


class UnpluggedCamera(FrameSource):
    """A camera pulled out after `frames` frames: raises what V4L2Source raises then. (No V4L2
    device exists here; everything downstream of the source is the real thing.)"""

    def __init__(self, path: str, fps: float, device: str, frames: int) -> None:
        self._inner = PacedFileSource(path, fps)
        self.name = device
        self.stats = self._inner.stats
        self._frames = frames

    @property
    def t0(self) -> float:
        return self._inner.t0

    def __iter__(self) -> Iterator[Frame]:
        for i, frame in enumerate(self._inner):
            if i == self._frames:
                raise SourceError(f"{self.name}: camera stopped delivering frames (unplugged?)")
            yield frame

    def close(self) -> None:
        self._inner.close()


def test_unplugged_camera_stops_cleanly_after_flushing(clip: Path, tmp_path: Path) -> None:
    cfg = load_config(clip / "scene.toml")
    sources: dict[str, FrameSource] = {
        "anterior": PacedFileSource(str(clip / "anterior.mp4"), 30.0),
        "posterior": UnpluggedCamera(str(clip / "posterior.mp4"), 30.0, "/dev/video2", 200),
    }
    audit = AuditLog(tmp_path / "audit.db")
    events = EventWriter(tmp_path / "events.jsonl")
    daemon = LiveDaemon(build_pipeline(cfg, None), sources, audit, events, Notifier({}))
    with pytest.raises(SourceError) as err:
        daemon.run(threading.Event())
    audit.close()
    events.close()
    assert str(err.value) == "/dev/video2: camera stopped delivering frames (unplugged?)"
    assert err.value.exit_code != 0
    assert daemon.processor.stats.per_camera["posterior"] == 200
    labels = [
        e
        for e in map(json.loads, (tmp_path / "events.jsonl").read_text().splitlines())
        if e["type"] == "label"
    ]
    con = sqlite3.connect(tmp_path / "audit.db")
    assert labels and [r[0] for r in con.execute("SELECT track FROM objects ORDER BY id")] == [
        e["track"] for e in labels
    ]
    assert not any(t.is_alive() for t in threading.enumerate() if t.name.startswith("capture:"))


def test_a_start_that_fails_after_the_learner_started_stops_the_learner(
    sim_short: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Anything that fails between the learner's start and the processing thread's (here the
    jets' outputs) must not leave the learner process running: the autouse leak check fails
    the test on a child left behind."""
    from daemon.runtime import live

    def no_module(cfg: object) -> None:
        raise SourceError("io: the I/O module is not there")

    monkeypatch.setattr(live, "open_jet_outputs", no_module)
    with pytest.raises(SourceError, match="I/O module"):
        live.run_live(load_config(sim_short / "scene.toml"), tmp_path / "state")


def test_events_written_after_close_are_counted_not_raised(tmp_path: Path) -> None:
    writer = EventWriter(tmp_path / "e.jsonl")
    writer.write({"type": "detection", "frame": 1})
    writer.close()
    late = threading.Thread(target=writer.write_all, args=([{"type": "label"}] * 3,))
    late.start()
    late.join()
    writer.close()  # twice is fine
    assert writer.after_close == 3
    assert (tmp_path / "e.jsonl").read_text() == '{"type":"detection","frame":1}\n'
