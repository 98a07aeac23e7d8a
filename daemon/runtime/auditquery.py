"""Reading the audit log (daemon/runtime/audit.py writes it): what an operator asks without SQL.

Read-only: the connection is opened with mode=ro while the daemon may be writing (WAL lets
readers and the one writer work at once), so a query never blocks a label being recorded. Time
ranges use the index on `labelled_at` (created by the writer's schema), so a day of a year's
rows is read without a scan (tools/bench_audit.py measures it)."""

from __future__ import annotations

import csv
import sqlite3
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from daemon.errors import EX_NOINPUT, VegbotError

EXPORT_COLUMNS = (
    "id", "run", "track", "posterior_track", "first_t", "last_t", "mark_cm", "across_cm",
    "radius_cm", "label_t", "label_frame", "removed", "moved", "labelled_at", "prediction",
    "model_version", "fired", "audited", "jet_miss", "jet_lane", "planned_on_s", "actual_on_s",
)


class AuditReadError(VegbotError):
    exit_code = EX_NOINPUT


@dataclass(frozen=True)
class Hour:
    start: float  # unix time of the hour's start
    objects: int
    removed: int  # labelled removed by the worker
    predicted: int  # had a prediction from a model
    predicted_remove: int  # ... with p_remove at or above the threshold
    fired: int  # a jet fired at it later
    audited: int  # would have fired, left to the worker on purpose
    jet_misses: int  # fired at, yet seen by the posterior camera


@dataclass(frozen=True)
class ModelUse:
    version: str
    objects: int
    first: float
    last: float
    agreement: float | None  # share of its predictions that matched the worker's label


def open_readonly(path: Path) -> sqlite3.Connection:
    if not path.is_file():
        raise AuditReadError(f"{path}: no audit log here")
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5.0)
        con.execute("SELECT 1 FROM objects LIMIT 1").fetchall()
    except sqlite3.Error as e:
        raise AuditReadError(f"{path}: cannot read the audit log: {e}") from None
    con.row_factory = sqlite3.Row
    return con


def _select(con: sqlite3.Connection, names: tuple[str, ...]) -> str:
    """The select list for `names`, NULL for a column this file's schema lacks: the reader opens
    read-only, so a version-1 log (no jet columns) is read as it is, never migrated."""
    have = {row[1] for row in con.execute("PRAGMA table_info(objects)")}
    return ", ".join(n if n in have else f"NULL AS {n}" for n in names)


def last(con: sqlite3.Connection, n: int) -> list[sqlite3.Row]:
    """The n most recently recorded objects, newest first."""
    cols = _select(con, EXPORT_COLUMNS)
    return con.execute(f"SELECT {cols} FROM objects ORDER BY id DESC LIMIT ?", (n,)).fetchall()


def _range(since: float | None, until: float | None) -> tuple[str, list[float]]:
    clauses, args = [], []
    if since is not None:
        clauses.append("labelled_at >= ?")
        args.append(since)
    if until is not None:
        clauses.append("labelled_at < ?")
        args.append(until)
    return (" WHERE " + " AND ".join(clauses) if clauses else ""), args


def hourly(
    con: sqlite3.Connection, since: float | None, until: float | None, threshold: float = 0.5
) -> list[Hour]:
    where, args = _range(since, until)
    sql = (
        "SELECT CAST(labelled_at / 3600 AS INTEGER) * 3600 AS hour, count(*), sum(removed), "
        "count(prediction), sum(prediction >= ?), sum(coalesce(fired, 0)), "
        "sum(coalesce(audited, 0)), sum(coalesce(jet_miss, 0)) "
        f"FROM (SELECT {_select(con, _HOURLY_COLUMNS)} FROM objects{where}) "
        "GROUP BY hour ORDER BY hour"
    )
    return [Hour(float(h), n, r or 0, p, pr or 0, f or 0, a or 0, m or 0)
            for h, n, r, p, pr, f, a, m in con.execute(sql, [threshold, *args])]


_HOURLY_COLUMNS = ("labelled_at", "removed", "prediction", "fired", "audited", "jet_miss")


def models(
    con: sqlite3.Connection, since: float | None, until: float | None, threshold: float = 0.5
) -> list[ModelUse]:
    """Each model version that served predictions in the range, in the order they served."""
    where, args = _range(since, until)
    cond = " AND model_version IS NOT NULL" if where else " WHERE model_version IS NOT NULL"
    sql = (
        "SELECT model_version, count(*), min(labelled_at), max(labelled_at), "
        "avg((prediction >= ?) = removed) "
        f"FROM objects{where}{cond} GROUP BY model_version ORDER BY min(labelled_at)"
    )
    return [ModelUse(str(v), n, a, b, agree)
            for v, n, a, b, agree in con.execute(sql, [threshold, *args])]


def rows(con: sqlite3.Connection, since: float | None, until: float | None) -> Iterator[Any]:
    where, args = _range(since, until)
    sql = f"SELECT {_select(con, EXPORT_COLUMNS)} FROM objects{where} ORDER BY labelled_at, id"
    cur = con.execute(sql, args)
    cur.row_factory = None  # plain tuples: the export streams millions of them
    yield from cur


def export_csv(
    con: sqlite3.Connection, out: IO[str], since: float | None, until: float | None
) -> int:
    """Write the rows of a time range as CSV, header first; returns the number of rows."""
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(EXPORT_COLUMNS)
    n = 0
    for row in rows(con, since, until):
        writer.writerow(row)
        n += 1
    return n
