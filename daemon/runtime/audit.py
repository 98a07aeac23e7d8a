"""The audit log: one SQLite row per labelled object, in the state directory.

Rows are queued by the processing thread and written by a thread of their own, a batch per
transaction, so a slow disk never stalls a camera. WAL mode with synchronous=NORMAL: a committed
batch survives kill -9 and the file is never left corrupt; only the last power-loss-unsynced
batches can be lost, and on kill -9 only rows still queued (under `BATCH_S`)."""

from __future__ import annotations

import logging
import os
import queue
import sqlite3
import threading
import time
from dataclasses import astuple, dataclass, fields
from pathlib import Path

from daemon.errors import VegbotError

log = logging.getLogger("vegbot.audit")

SCHEMA_VERSION = 2
SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY,
    started REAL NOT NULL,          -- unix time, for people reading the log
    config TEXT,
    pid INTEGER
);
CREATE TABLE IF NOT EXISTS objects (
    id INTEGER PRIMARY KEY,
    run INTEGER NOT NULL REFERENCES runs(id),
    track INTEGER NOT NULL,         -- anterior track id, unique within a run
    posterior_track INTEGER,
    first_t REAL,                   -- seconds on the run's monotonic clock
    last_t REAL,
    mark_cm REAL,                   -- belt odometer when the object crossed the anterior centre
    across_cm REAL,
    radius_cm REAL,
    label_t REAL NOT NULL,
    label_frame INTEGER NOT NULL,   -- posterior frame index when the label was decided
    removed INTEGER NOT NULL,       -- the label: 1 = the worker took it
    moved INTEGER NOT NULL,
    labelled_at REAL NOT NULL,      -- unix time
    prediction REAL,                -- p_remove from the model; NULL until a learner exists
    model_version TEXT,
    fired INTEGER,
    UNIQUE (run, track)
);
"""


@dataclass(frozen=True)
class AuditRow:
    track: int
    posterior_track: int | None
    first_t: float | None
    last_t: float | None
    mark_cm: float | None
    across_cm: float | None
    radius_cm: float | None
    label_t: float
    label_frame: int
    removed: bool
    moved: bool
    labelled_at: float
    prediction: float | None = None  # p_remove made before the label; None without a model
    model_version: str | None = None
    fired: bool | None = None  # a jet pulse was committed for it; None: jets not in this run
    audited: bool | None = None  # would have fired; left to the worker on purpose
    jet_miss: bool | None = None  # fired at, yet seen at the posterior view
    jet_lane: int | None = None
    planned_on_s: float | None = None  # coil on-edge asked for, run seconds
    actual_on_s: float | None = None  # on-edge the module reported (simulated module only)


# Version 2 adds the jets' columns (`fired` was in version 1's table, unused).
_V2_COLUMNS = {"audited": "INTEGER", "jet_miss": "INTEGER", "jet_lane": "INTEGER",
               "planned_on_s": "REAL", "actual_on_s": "REAL"}


_COLUMNS = [f.name for f in fields(AuditRow)]
_INSERT = (
    f"INSERT INTO objects (run, {', '.join(_COLUMNS)}) VALUES (?, {', '.join('?' * len(_COLUMNS))})"
)


class AuditLog:
    BATCH_S = 0.5  # how long a row may wait in memory before it is committed

    def __init__(self, path: Path, config: str | None = None) -> None:
        self.path = path
        self.written = 0
        self.error: str | None = None  # set by the writer thread; the daemon stops on it
        self._q: queue.Queue[AuditRow | None] = queue.Queue()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(path, check_same_thread=False)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.execute("PRAGMA busy_timeout=5000")
            self._migrate()
            with self._db:
                cur = self._db.execute(
                    "INSERT INTO runs (started, config, pid) VALUES (?, ?, ?)",
                    (time.time(), config, os.getpid()),
                )
            assert cur.lastrowid is not None
            self.run = cur.lastrowid
        except (OSError, sqlite3.Error) as e:
            raise VegbotError(f"{path}: cannot open audit log: {e}") from None
        # Only the writer thread touches the connection from here on.
        self._thread = threading.Thread(target=self._run, name="audit", daemon=True)
        self._thread.start()

    def _migrate(self) -> None:
        version = self._db.execute("PRAGMA user_version").fetchone()[0]
        if version > SCHEMA_VERSION:
            raise sqlite3.DatabaseError(
                f"schema version {version} is newer than this vegbot ({SCHEMA_VERSION})"
            )
        self._db.executescript("BEGIN;" + SCHEMA + "COMMIT;")
        # A fresh table is made as version 1 and migrated like an old one: one path for both.
        have = {r[1] for r in self._db.execute("PRAGMA table_info(objects)")}
        add = "".join(f"ALTER TABLE objects ADD COLUMN {name} {kind};"
                      for name, kind in _V2_COLUMNS.items() if name not in have)
        self._db.executescript(f"BEGIN;{add}PRAGMA user_version={SCHEMA_VERSION};COMMIT;")

    def record(self, row: AuditRow) -> None:
        self._q.put(row)

    def close(self) -> None:
        """Write everything queued, then close. Safe to call twice."""
        if self._thread.is_alive():
            self._q.put(None)
            self._thread.join()
        self._db.close()

    def _run(self) -> None:
        pending: list[AuditRow] = []
        closing = False
        while not closing:
            closing = self._gather(pending)
            if pending and self._write(pending):
                pending = []
        if pending:
            log.error("%s: %d audit rows could not be written", self.path, len(pending))

    def _gather(self, pending: list[AuditRow]) -> bool:
        """Block for one row, then take whatever else arrives within BATCH_S. True at close."""
        item = self._q.get()
        deadline = time.monotonic() + self.BATCH_S
        while item is not None:
            pending.append(item)
            try:
                item = self._q.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return False
        return True

    def _write(self, rows: list[AuditRow]) -> bool:
        try:
            with self._db:
                self._db.executemany(_INSERT, [(self.run, *astuple(r)) for r in rows])
        except sqlite3.Error as e:
            # Kept in memory and retried with the next batch; the daemon stops on self.error,
            # and close() tries once more.
            self.error = f"{self.path}: cannot write audit log: {e}"
            return False
        self.written += len(rows)
        self.error = None
        return True
