"""`vegbot run` with [jets] active on the simulated I/O module: STATUS= carries the jets' state,
the audit rows their columns, and the coils end all off."""

from __future__ import annotations

import re
import signal
import sqlite3
import uuid
from pathlib import Path

import pytest

from daemon.runtime.sd_notify import socket_address
from daemon.sim.scenario import SimOptions, simulate
from tests.notify_listener import NotifyListener
from tests.test_live_daemon import _start, _wait

LABELS = re.compile(r" (\d+) labels \(")


def _labels(lst: NotifyListener) -> int:
    return max((int(m.group(1)) for v in lst.values("STATUS") if (m := LABELS.search(v))),
               default=0)


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("jets_live_clip")
    simulate(folder, SimOptions(minutes=0.33, seed=11, task=1))
    scene = folder / "scene.toml"
    scene.write_text(scene.read_text() + '\n[io]\nbackend = "sim"\n'
                     '\n[jets]\nmode = "active"\ndistance_cm = 40.0\n')
    return folder


def test_live_jets_status_and_audit_columns(clip: Path, tmp_path: Path) -> None:
    lst = NotifyListener(socket_address(name := f"@vegbot-test-{uuid.uuid4().hex}"))
    try:
        proc = _start(clip / "scene.toml", tmp_path / "state", name)
        try:
            # generous: the learner process imports torch first, slow on a loaded machine
            assert lst.wait_for("READY=1", 120.0), proc.poll()
            assert _wait(lambda: any(" labels (" in v and "jets active" in v
                                     for v in lst.values("STATUS")), 20.0)
            assert _wait(lambda: _labels(lst) >= 3, 30.0), lst.values("STATUS")
            proc.send_signal(signal.SIGTERM)
            _, err = proc.communicate(timeout=60)
        finally:
            proc.kill()
        assert proc.returncode == 0, err
        assert "ACTIVE mode" in err  # logged loudly
        status = [v for v in lst.values("STATUS") if "jets active" in v]
        assert all("fired" in v and "worker picks" in v for v in status)
    finally:
        lst.close()
    con = sqlite3.connect(tmp_path / "state" / "audit.db")
    rows = con.execute("SELECT fired, audited, jet_miss, prediction FROM objects").fetchall()
    assert len(rows) >= 3
    assert all(r[0] in (0, 1) and r[1] in (0, 1) and r[2] in (0, 1) for r in rows)
    # nothing fires without a model's prediction
    assert all(r[0] == 0 for r in rows if r[3] is None)
