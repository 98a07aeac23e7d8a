"""The audit log on a real SQLite file: batched writes, reopening, and kill -9 mid-write."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from daemon.runtime.audit import AuditLog, AuditRow


def _row(track: int, removed: bool = False) -> AuditRow:
    return AuditRow(
        track=track,
        posterior_track=None if removed else track + 1000,
        first_t=1.0,
        last_t=2.0,
        mark_cm=50.0,
        across_cm=-1.5,
        radius_cm=3.0,
        label_t=4.5,
        label_frame=135,
        removed=removed,
        moved=False,
        labelled_at=time.time(),
    )


def test_rows_are_written_and_close_flushes(tmp_path: Path) -> None:
    db = tmp_path / "state" / "audit.db"
    audit = AuditLog(db, config="scene.toml")
    for i in range(1, 51):
        audit.record(_row(i, removed=i % 7 == 0))
    audit.close()
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    rows = con.execute("SELECT track, removed, prediction, model_version, fired FROM objects")
    got = rows.fetchall()
    assert [r[0] for r in got] == list(range(1, 51))
    assert sum(r[1] for r in got) == 7
    assert all(r[2:] == (None, None, None) for r in got)  # for the learner to fill in later


def test_a_second_run_appends_under_its_own_run_id(tmp_path: Path) -> None:
    db = tmp_path / "audit.db"
    for _ in range(2):
        audit = AuditLog(db)
        audit.record(_row(1))  # track ids restart with every run
        audit.close()
    con = sqlite3.connect(db)
    assert con.execute("SELECT run, track FROM objects ORDER BY run").fetchall() == [(1, 1), (2, 1)]


def test_unwritable_state_dir_is_a_one_line_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    try:
        AuditLog(blocker / "audit.db")
    except Exception as e:
        assert str(blocker) in str(e) and "\n" not in str(e)
    else:
        raise AssertionError("expected an error")


WRITER = """
import sys, time
from pathlib import Path
from daemon.runtime.audit import AuditLog, AuditRow
audit = AuditLog(Path(sys.argv[1]))
audit.BATCH_S = 0.01
i = 0
while True:
    i += 1
    audit.record(AuditRow(i, None, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, i, i % 2 == 0, False, time.time()))
    if i % 50 == 0:
        time.sleep(0.001)
"""


def test_kill_9_while_writing_leaves_a_sound_db(tmp_path: Path) -> None:
    db = tmp_path / "audit.db"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(db)], cwd=Path(__file__).parents[1])
    try:
        deadline = time.monotonic() + 20
        count = 0
        while count < 2000 and time.monotonic() < deadline:
            time.sleep(0.1)
            if db.exists():
                try:
                    ro = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
                    count = ro.execute("SELECT count(*) FROM objects").fetchone()[0]
                    ro.close()
                except sqlite3.OperationalError:
                    pass  # schema not there yet
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(10)
    assert count >= 2000
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    tracks = [r[0] for r in con.execute("SELECT track FROM objects ORDER BY id")]
    assert len(tracks) >= count and tracks == list(range(1, len(tracks) + 1))  # no holes
