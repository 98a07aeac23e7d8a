"""The audit log's jets columns: a version-1 file is migrated in place, old rows kept."""

from __future__ import annotations

import sqlite3
import time
from pathlib import Path

from daemon.runtime.audit import SCHEMA, AuditLog, AuditRow


def test_version_1_log_gains_the_jets_columns_and_keeps_its_rows(tmp_path: Path) -> None:
    db = tmp_path / "audit.db"
    con = sqlite3.connect(db)
    con.executescript(SCHEMA + "PRAGMA user_version=1;")  # the version-1 table as shipped
    con.execute("INSERT INTO runs (started) VALUES (1.0)")
    con.execute("INSERT INTO objects (run, track, label_t, label_frame, removed, moved, "
                "labelled_at) VALUES (1, 9, 1.0, 30, 1, 0, ?)", (time.time(),))
    con.commit()
    con.close()
    audit = AuditLog(db)
    audit.record(AuditRow(3, None, 1.0, 2.0, 0.0, 0.5, 3.0, 4.0, 120, False, False, time.time(),
                          0.93, "4", fired=True, audited=False, jet_miss=True, jet_lane=1,
                          planned_on_s=2.871, actual_on_s=2.8716))
    audit.close()
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA user_version").fetchone()[0] == 2
    rows = con.execute("SELECT track, fired, audited, jet_miss, jet_lane, planned_on_s, "
                       "actual_on_s FROM objects ORDER BY id").fetchall()
    assert rows == [(9, None, None, None, None, None, None), (3, 1, 0, 1, 1, 2.871, 2.8716)]
    AuditLog(db).close()  # opening a version-2 file again changes nothing
    assert sqlite3.connect(db).execute("SELECT COUNT(*) FROM objects").fetchone()[0] == 2
