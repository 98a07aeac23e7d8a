"""The live daemon's children are supervised: a learner killed with SIGKILL (the OOM killer, a
segfault) is restarted and resumes from its checkpoint while the last model keeps serving, and
the main process never loads torch. `vegbot run` as a real subprocess on paced footage."""

from __future__ import annotations

import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from daemon.runtime.sd_notify import socket_address
from daemon.sim.scenario import SimOptions, simulate
from tests.notify_listener import NotifyListener

REPO = Path(__file__).resolve().parents[1]
STEP = re.compile(r"learner step (\d+)")
MODEL = re.compile(r", model (\d+)")


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """70 s of simulated belt (a restart on a loaded machine takes a while), checkpointing
    every 2 belt seconds so that a kill has one to resume from."""
    folder = tmp_path_factory.mktemp("supervised_clip")
    simulate(folder, SimOptions(minutes=1.2, seed=12, task=1))
    scene = (folder / "scene.toml").read_text()
    (folder / "often.toml").write_text(scene + "\n[learn]\ncheckpoint_every_s = 2.0\n")
    return folder


@pytest.fixture
def listener() -> Iterator[tuple[str, NotifyListener]]:
    name = f"@vegbot-test-{uuid.uuid4().hex}"
    lst = NotifyListener(socket_address(name))
    yield name, lst
    lst.close()


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
    return out


def _learner(pid: int) -> int | None:
    for c in _children(pid):
        try:
            cmd = Path(f"/proc/{c}/cmdline").read_bytes()
        except OSError:
            continue
        if b"multiprocessing" in cmd and b"resource_tracker" not in cmd:
            return c
    return None


def _wait(cond: object, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():  # type: ignore[operator]
            return True
        time.sleep(0.1)
    return False


def _serving(lst: NotifyListener) -> int:
    """The model serving, as the last STATUS= says (0: none yet)."""
    models = [int(m.group(1)) for v in lst.values("STATUS") if (m := MODEL.search(v))]
    return models[-1] if models else 0


def _steps(lst: NotifyListener) -> list[int]:
    return [int(m.group(1)) for v in lst.values("STATUS") if (m := STEP.search(v))]


def test_sigkilled_learner_is_restarted_and_resumes_from_its_checkpoint(
    clip: Path, tmp_path: Path, listener: tuple[str, NotifyListener]
) -> None:
    name, lst = listener
    state, events = tmp_path / "state", tmp_path / "events.jsonl"
    env = {k: v for k, v in os.environ.items() if k not in ("WATCHDOG_USEC", "WATCHDOG_PID")}
    env["NOTIFY_SOCKET"] = name
    proc = subprocess.Popen(
        [sys.executable, "-m", "daemon", "run", "--config", str(clip / "often.toml"),
         "--state-dir", str(state), "--events", str(events)],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        assert lst.wait_for("READY=1", 90.0), proc.poll()
        maps = Path(f"/proc/{proc.pid}/maps").read_text()
        assert "torch" not in maps  # the learner child has it, the main process does not
        assert _wait(lambda: (state / "checkpoint.pt").exists() and _serving(lst) > 0, 120.0), \
            lst.values("STATUS")[-3:]
        first = _learner(proc.pid)
        assert first is not None
        os.kill(first, signal.SIGKILL)
        assert _wait(lambda: any("learner running, 1 restarts" in v
                                 for v in lst.values("STATUS")), 90.0), lst.values("STATUS")[-3:]
        second = _learner(proc.pid)
        assert second is not None and second != first
        restarted = len(lst.values("STATUS"))
        assert _wait(lambda: max(_steps(lst)[restarted:], default=0) > 0, 30.0)
        assert "torch" not in Path(f"/proc/{proc.pid}/maps").read_text()
        proc.send_signal(signal.SIGTERM)
        stop_at = time.monotonic()
        out, err = proc.communicate(timeout=20)
        stop_s = time.monotonic() - stop_at
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err[-2000:]
    assert stop_s < 20.0  # TimeoutStopSec
    assert f"learner process {first} exited with code -9" in err, err[-2000:]
    resumed = re.search(r"learner process \d+ restarted \(restart 1\): resumed at step (\d+)", err)
    assert resumed and int(resumed.group(1)) > 0, err[-2000:]  # from the checkpoint, not 0
    all_events = [json.loads(line) for line in events.read_text().splitlines()]
    models = [e["model"] for e in all_events if e["type"] == "prediction"]
    served = [m for m in models if m]
    assert served and served == sorted(served)  # the last model kept serving, none went back
    assert models.index(served[0]) + len(served) == len(models)  # never 0 again once served
    labels = [e for e in all_events if e["type"] == "label"]
    con = sqlite3.connect(state / "audit.db")
    assert con.execute("SELECT count(*) FROM objects").fetchone()[0] == len(labels) > 0


REPLAY_NO_TORCH = """
import sys
from pathlib import Path
from daemon.config import load_config
from daemon.runtime.replay import run_replay
summary = run_replay(load_config(sys.argv[1]), sys.argv[2], progress=False,
                     state_dir=Path(sys.argv[3]))
assert summary.learning is not None and summary.learning.models > 0, summary
print("torch" in sys.modules)
"""


def test_replay_with_learning_never_imports_torch_in_the_main_process(
    sim_short: Path, tmp_path: Path
) -> None:
    out = subprocess.run(
        [sys.executable, "-c", REPLAY_NO_TORCH, str(sim_short / "scene.toml"),
         str(tmp_path / "e.jsonl"), str(tmp_path / "state")],
        cwd=REPO, capture_output=True, text=True, timeout=600,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "False"


def test_labels_held_for_a_dead_learner_are_bounded_oldest_dropped() -> None:
    from daemon.learn.process import _Mailbox

    box = _Mailbox(max_labels=3)
    for i in range(5):
        box.put(("label", i, False, None))
        box.put(("step", i))
    assert box.dropped == 2
    # A new child gets the labels still held, newest three, and none of the old schedule.
    import multiprocessing as mp

    rx, tx = mp.Pipe(duplex=False)
    box.attach(tx)
    got = [rx.recv() for _ in range(3)]
    box.detach()
    rx.close()
    assert [m[:2] for m in got] == [("label", 2), ("label", 3), ("label", 4)]


def test_live_keeps_predictions_only_of_tracks_the_observer_may_still_label() -> None:
    from types import SimpleNamespace

    from daemon.events import PredictionLedger
    from daemon.runtime.live import Processor

    ledger = PredictionLedger()
    for track in (3, 7, 8):  # 8: stitched into 7; 3: its prediction came after its label
        ledger.predicted({"type": "prediction", "track": track, "frame": 1, "t": 0.0,
                          "p_remove": 0.5, "model": 1})
    proc = Processor.__new__(Processor)
    pending = [SimpleNamespace(id=7), SimpleNamespace(id=9)]
    proc.pipe = SimpleNamespace(observer=SimpleNamespace(pending=pending),  # type: ignore[assignment]
                                ledger=ledger)
    proc._forget_unlabellable()
    assert set(ledger.unlabelled()) == {7}
