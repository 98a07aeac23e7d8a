"""`vegbot audit` on a real audit log written by the daemon's own writer (AuditLog), read while
the writer still holds it open, as an operator would on a running appliance."""

from __future__ import annotations

import csv
import sqlite3
from datetime import datetime
from pathlib import Path

import pytest

from daemon.cli import main
from daemon.cli.audit import AuditUsageError, parse_time
from daemon.runtime import audit
from daemon.runtime import auditquery as q
from daemon.runtime.audit import AuditLog, AuditRow

H = 1_780_000_000.0 // 3600 * 3600  # an hour boundary


def _row(track: int, at: float, removed: bool, pred: float | None, model: str | None) -> AuditRow:
    return AuditRow(track=track, posterior_track=None if removed else 100 + track, first_t=1.0,
                    last_t=2.0, mark_cm=10.0, across_cm=0.5, radius_cm=3.0, label_t=3.0,
                    label_frame=90, removed=removed, moved=False, labelled_at=at,
                    prediction=pred, model_version=model)


# hour 0: 3 objects, 1 removed, 2 predicted by model 1 (one "remove", right); hour 1: nothing;
# hour 2: 2 objects by model 2, both removed, one predicted remove (and the jet fired at it).
# Track 2 would have fired and was left to the worker (audited).
ROWS = [
    _row(1, H + 10, False, None, None),
    _row(2, H + 20, True, 0.8, "1"),
    _row(3, H + 3599, False, 0.2, "1"),
    _row(4, H + 7200, True, 0.9, "2"),
    _row(5, H + 7300, True, 0.1, "2"),
]


@pytest.fixture
def db(tmp_path: Path):  # type: ignore[no-untyped-def]
    log = AuditLog(tmp_path / "audit.db", config="test")
    for r in ROWS:
        log.record(r)
    log.close()
    rw = sqlite3.connect(tmp_path / "audit.db")
    with rw:
        rw.execute("UPDATE objects SET fired = 1, jet_lane = 0, planned_on_s = 7.5, "
                   "actual_on_s = 7.501 WHERE track = 4")
        rw.execute("UPDATE objects SET fired = 0, audited = 1 WHERE track = 2")
    rw.close()
    writer = AuditLog(tmp_path / "audit.db", config="still running")  # holds the db open
    yield tmp_path / "audit.db"
    writer.close()


def _iso(t: float) -> str:
    return datetime.fromtimestamp(t).astimezone().isoformat(timespec="seconds")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_hourly_counts(db: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "audit", "--db", str(db), "hourly", "--since", _iso(H),
                     "--until", _iso(H + 3 * 3600))
    assert rc == 0
    lines = [line.split() for line in out.splitlines()[1:]]
    assert [line[1:] for line in lines] == [["3", "1", "2", "1", "0", "1", "0"],
                                            ["2", "2", "2", "1", "1", "0", "0"]]
    assert lines[0][0] == _iso(H) and lines[1][0] == _iso(H + 7200)


def test_last_is_newest_first(db: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "audit", "--db", str(db), "last", "-n", "2")
    tracks = [line.split()[2] for line in out.splitlines()[1:]]
    assert rc == 0 and tracks == ["5", "4"]
    assert out.splitlines()[1].split()[3:] == ["yes", "0.100", "2", "-"]


def test_models_served(db: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "audit", "--db", str(db), "models", "--since", _iso(H))
    rows = [line.split()[:3] for line in out.splitlines()[1:]]
    assert rc == 0 and rows == [["1", "2", "100.0%"], ["2", "2", "50.0%"]]


def test_export_a_time_range(db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "range.csv"
    rc, _, err = run(capsys, "audit", "--db", str(db), "export", "--since", _iso(H + 20),
                     "--until", _iso(H + 7200), "--out", str(out))
    got = list(csv.DictReader(out.open()))
    # since inclusive, until exclusive
    assert rc == 0 and [r["track"] for r in got] == ["2", "3"] and err.strip() == "2 rows"
    assert list(got[0]) == list(q.EXPORT_COLUMNS)
    assert got[0]["removed"] == "1" and got[0]["model_version"] == "1"
    assert got[0]["audited"] == "1" and got[0]["fired"] == "0" and got[0]["jet_lane"] == ""


def test_a_version_1_log_is_read_as_it_is(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """A log written before the jet columns existed exports them empty and is never migrated
    by a reader (which opens it read-only)."""
    path = tmp_path / "v1.db"
    con = sqlite3.connect(path)
    con.executescript(audit.SCHEMA + "PRAGMA user_version = 1;")
    con.execute("INSERT INTO runs (id, started) VALUES (1, ?)", (H,))
    con.execute("INSERT INTO objects (run, track, label_t, label_frame, removed, moved, "
                "labelled_at, fired) VALUES (1, 7, 3.0, 90, 1, 0, ?, 1)", (H + 5,))
    con.commit()
    con.close()
    out = tmp_path / "v1.csv"
    rc, _, _ = run(capsys, "audit", "--db", str(path), "export", "--out", str(out))
    (got,) = list(csv.DictReader(out.open()))
    assert rc == 0 and got["track"] == "7" and got["fired"] == "1"
    assert [got[c] for c in ("audited", "jet_miss", "jet_lane", "planned_on_s")] == [""] * 4
    rc, text, _ = run(capsys, "audit", "--db", str(path), "hourly", "--since", _iso(H))
    assert rc == 0 and text.splitlines()[1].split()[1:] == ["1", "1", "0", "0", "1", "0", "0"]
    assert sqlite3.connect(path).execute("PRAGMA user_version").fetchone()[0] == 1


def test_time_ranges_use_the_index(db: Path) -> None:
    con = q.open_readonly(db)
    plan = " ".join(str(r[3]) for r in con.execute(
        "EXPLAIN QUERY PLAN SELECT count(*) FROM objects WHERE labelled_at >= ? AND "
        "labelled_at < ?", (H, H + 1)))
    con.close()
    assert "objects_labelled_at" in plan, plan


def test_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = run(capsys, "audit", "--db", str(tmp_path / "none.db"), "last")
    assert rc == 66 and err.strip() == f"vegbot: {tmp_path / 'none.db'}: no audit log here"
    (tmp_path / "junk.db").write_bytes(b"not sqlite at all, just bytes" * 100)
    rc, _, err = run(capsys, "audit", "--db", str(tmp_path / "junk.db"), "hourly")
    assert rc == 66 and "cannot read the audit log" in err and err.count("\n") == 1
    rc, _, err = run(capsys, "audit", "--db", str(tmp_path / "junk.db"), "hourly", "--since",
                     "yesterday")
    assert rc == 64 and "'yesterday': not a time" in err


def test_parse_time() -> None:
    now = 1_000_000.0
    assert parse_time("now", now) == now
    assert parse_time("24h", now) == now - 86400
    assert parse_time("90m", now) == now - 5400
    assert parse_time("7d", now) == now - 7 * 86400
    assert parse_time("2026-12-14T08:00+00:00") == 1797235200.0
    with pytest.raises(AuditUsageError):
        parse_time("-3h", now)
