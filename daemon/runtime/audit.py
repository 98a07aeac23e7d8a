"""The audit log: one SQLite row per labelled object, in the state directory.

Rows are queued by the processing thread and written by a thread of their own, a batch per
transaction, so a slow disk never stalls a camera. WAL mode with synchronous=NORMAL: a committed
batch survives kill -9 and the file is never left corrupt; only the last power-loss-unsynced
batches can be lost, and on kill -9 only rows still queued (under `BATCH_S`)."""

from __future__ import annotations

import itertools
import logging
import os
import queue
import shutil
import sqlite3
import threading
import time
from dataclasses import astuple, dataclass, fields
from pathlib import Path

from daemon.config import AuditConfig
from daemon.errors import VegbotError
from daemon.storage import OnceLog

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
-- vegbot audit's time ranges (daemon/runtime/auditquery.py); built once, at the first start.
CREATE INDEX IF NOT EXISTS objects_labelled_at ON objects (labelled_at);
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
    # How long a row may wait in memory before it is committed. Every commit appends whole
    # pages to the WAL whatever it holds: at 0.5 s and ~1 row a commit that was ≈ 3.8 KB a row,
    # ≈ 400 MB a day at one object a second (tools/soak.py); 2 s and 1 KB pages cut it ~8-fold,
    # for at most 2 s of rows lost to a kill -9.
    BATCH_S = 2.0
    PAGE_SIZE = 1024  # set when the file is created; a 112 B row needs no bigger page
    RETENTION_EVERY_S = 600.0  # how often rows past the age or size limit are deleted
    MAX_WAITING = 20_000  # rows kept in memory while the disk is full (≈ 2 MB); oldest go first

    def __init__(self, path: Path, config: str | None = None,
                 retention: AuditConfig | None = None) -> None:
        self.path = path
        self.written = 0
        self.deleted = 0  # rows removed by retention
        self.dropped = 0  # rows lost: the disk stayed full too long, or recorded after close
        self._closing = False
        self.error: str | None = None  # set by the writer thread; the daemon stops on it
        self.retention = retention or AuditConfig()
        self._q: queue.Queue[AuditRow | None] = queue.Queue()
        self._config = config
        self._full = OnceLog(log, "audit_disk_full")
        self._losing = OnceLog(log, "audit_rows_lost")
        self.run: int | None = None
        self._db: sqlite3.Connection | None = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._open()
        except sqlite3.Error as e:
            if not (_is_full(e) or _no_room(path.parent)):
                raise VegbotError(f"{path}: cannot open audit log: {e}") from None
            # A full disk must not keep the unit from starting: rows wait in memory.
            self._full.bad(f"{path}: disk full, audit rows wait in memory: {e}")
            self._drop_connection()
        except OSError as e:
            raise VegbotError(f"{path}: cannot open audit log: {e}") from None
        self._next_retention = 0.0
        # Only the writer thread touches the connection from here on.
        self._thread = threading.Thread(target=self._run, name="audit", daemon=True)
        self._thread.start()

    def _open(self) -> None:
        self._db = db = sqlite3.connect(self.path, check_same_thread=False)
        db.execute(f"PRAGMA page_size={self.PAGE_SIZE}")  # no effect on an existing file
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=NORMAL")
        db.execute("PRAGMA busy_timeout=5000")
        self._migrate(db)
        self._start_run(db)

    def _drop_connection(self) -> None:
        if self._db is not None:
            self._db.close()
        self._db = None
        self.run = None

    def _migrate(self, db: sqlite3.Connection) -> None:
        version = db.execute("PRAGMA user_version").fetchone()[0]
        if version > SCHEMA_VERSION:
            raise sqlite3.DatabaseError(
                f"schema version {version} is newer than this vegbot ({SCHEMA_VERSION})"
            )
        if version < SCHEMA_VERSION:
            db.executescript("BEGIN;" + SCHEMA + "COMMIT;")
            # A fresh table is made as version 1 and migrated like an old one: one path.
            have = {r[1] for r in db.execute("PRAGMA table_info(objects)")}
            add = "".join(f"ALTER TABLE objects ADD COLUMN {name} {kind};"
                          for name, kind in _V2_COLUMNS.items() if name not in have)
            db.executescript(f"BEGIN;{add}PRAGMA user_version={SCHEMA_VERSION};COMMIT;")

    def _start_run(self, db: sqlite3.Connection) -> None:
        with db:
            cur = db.execute(
                "INSERT INTO runs (started, config, pid) VALUES (?, ?, ?)",
                (time.time(), self._config, os.getpid()),
            )
        assert cur.lastrowid is not None
        self.run = cur.lastrowid

    def record(self, row: AuditRow) -> None:
        if self._closing:  # a processing thread that overran its stop budget
            self.dropped += 1
            return
        self._q.put(row)

    def close(self) -> None:
        """Write everything queued, then close. Safe to call twice."""
        self._closing = True
        if self._thread.is_alive():
            self._q.put(None)
            self._thread.join()
        if self._db is not None:
            self._db.close()

    def _run(self) -> None:
        pending: list[AuditRow] = []
        closing = False
        while not closing:
            self._retain()
            closing = self._gather(pending)
            if pending and self._write(pending):
                pending = []
            elif len(pending) > self.MAX_WAITING:
                lost = len(pending) - self.MAX_WAITING
                del pending[:lost]
                self.dropped += lost
                self._losing.bad(f"{self.path}: disk still full, {self.MAX_WAITING} rows "
                                 "waiting: the oldest waiting audit rows are being lost")
        if pending:
            log.error("%s: %d audit rows could not be written", self.path, len(pending))
        if self.dropped:
            log.error("%s: %d audit rows lost in all while the disk was full", self.path,
                      self.dropped, extra={"STORAGE_EVENT": "audit_rows_lost"})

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
            if self._db is None:  # the disk was full at start
                self._open()
            assert self._db is not None
            with self._db:
                self._db.executemany(_INSERT, [(self.run, *astuple(r)) for r in rows])
        except sqlite3.Error as e:
            # Kept in memory and retried with the next batch. A full disk is waited out (the
            # rows already committed are safe: SQLite rolls back only this transaction); any
            # other error stops the daemon, and close() tries once more.
            if _is_full(e) or _no_room(self.path.parent):
                self._full.bad(f"{self.path}: disk full, {len(rows)} audit rows wait in memory")
                self._next_retention = 0.0  # deleting old rows may make room
                if self.run is None:
                    self._drop_connection()
            else:
                self.error = f"{self.path}: cannot write audit log: {e}"
            return False
        self.written += len(rows)
        self.error = None
        self._full.good(f"{self.path}: audit rows written again")
        self._losing.good(f"{self.path}: no more audit rows lost ({self.dropped} lost so far)")
        return True

    def _retain(self) -> None:
        """Delete rows older than keep_days, then the oldest rows while the live pages take more
        than max_mb. SQLite reuses the freed pages, so the file stops growing at the cap."""
        now = time.monotonic()
        db = self._db
        if now < self._next_retention or db is None:
            return
        self._next_retention = now + self.RETENTION_EVERY_S
        try:
            deleted = self._delete_older_than(db, time.time() - self.retention.keep_days * 86400)
            limit = self.retention.max_mb * 1e6
            while (used := self._used_bytes(db)) > limit:
                rows = db.execute("SELECT count(*) FROM objects").fetchone()[0]
                if not rows:
                    break
                # Down to 95 % of the cap, so this runs once per cap's worth of 5 % growth.
                n = max(1, int(rows * (used - 0.95 * limit) / used))
                with db:
                    db.execute("DELETE FROM objects WHERE id IN "
                                     "(SELECT id FROM objects ORDER BY id LIMIT ?)", (n,))
                deleted += n
        except sqlite3.Error as e:
            log.warning("%s: audit retention failed, retried later: %s", self.path, e)
            return
        if deleted:
            self.deleted += deleted
            log.info("%s: %d audit rows past retention deleted (keep_days %g, max_mb %g)",
                     self.path, deleted, self.retention.keep_days, self.retention.max_mb)

    def _delete_older_than(self, db: sqlite3.Connection, cutoff: float) -> int:
        """Rows labelled before `cutoff`, oldest first (ids grow with time), a chunk at a time:
        the cost is the rows deleted, not the table."""
        total = 0
        while True:
            oldest = db.execute(
                "SELECT id, labelled_at FROM objects ORDER BY id LIMIT 5000").fetchall()
            old = list(itertools.takewhile(lambda r: r[1] < cutoff, oldest))
            if not old:
                return total
            with db:
                db.execute("DELETE FROM objects WHERE id <= ?", (old[-1][0],))
            total += len(old)
            if len(old) < len(oldest):
                return total

    def _used_bytes(self, db: sqlite3.Connection) -> int:
        page = db.execute("PRAGMA page_size").fetchone()[0]
        count = db.execute("PRAGMA page_count").fetchone()[0]
        free = db.execute("PRAGMA freelist_count").fetchone()[0]
        return int(page * (count - free))


def _no_room(folder: Path) -> bool:
    """Opening a WAL database on a full disk fails as an I/O error (its -shm index cannot
    grow), not as SQLITE_FULL: tell the two apart by the free space."""
    try:
        return shutil.disk_usage(folder).free < 65536
    except OSError:
        return False


def _is_full(e: sqlite3.Error) -> bool:
    return getattr(e, "sqlite_errorcode", None) == sqlite3.SQLITE_FULL or "disk is full" in str(e)
