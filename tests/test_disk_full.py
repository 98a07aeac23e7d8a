"""A full disk, for real: the state directory on an 8 MB tmpfs, filled up. Committed audit rows
are never lost, no temporary file is left behind, checkpoints are skipped (and logged once)
while learning and serving go on, and everything resumes once there is room again.

`ulimit -f` would give EFBIG, not ENOSPC, and no sqlite SQLITE_FULL: this needs a real small
file system, so it runs as root (mount -t tmpfs) and is skipped elsewhere."""

from __future__ import annotations

import errno
import logging
import os
import sqlite3
import subprocess
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from daemon.config import LearnConfig
from daemon.runtime.audit import AuditLog, AuditRow
from daemon.serve.modelstore import write_atomic


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def fill(folder: Path, leave: int = 0) -> Path:
    """Fill the file system up to `leave` bytes free; returns the filler file."""
    filler = folder / "filler"
    with open(filler, "wb", buffering=0) as fh:
        for size in (1 << 20, 4096, 1):  # down to the last byte
            try:
                while True:
                    fh.write(b"\0" * size)
            except OSError as e:
                assert e.errno == errno.ENOSPC
    if leave:
        os.truncate(filler, max(0, filler.stat().st_size - leave))
    return filler


def temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(".*tmp*")]


def row(track: int) -> AuditRow:
    return AuditRow(track=track, posterior_track=None, first_t=1.0, last_t=2.0, mark_cm=3.0,
                    across_cm=4.0, radius_cm=5.0, label_t=6.0, label_frame=7, removed=False,
                    moved=False, labelled_at=time.time())


def test_write_atomic_on_a_full_disk_leaves_the_old_file_and_no_temporary(
    small_disk: Path,
) -> None:
    target = small_disk / "model.onnx"
    write_atomic(target, b"old model")
    fill(small_disk, leave=100_000)
    with pytest.raises(OSError) as exc:
        write_atomic(target, os.urandom(1_000_000))
    assert exc.value.errno == errno.ENOSPC
    assert target.read_bytes() == b"old model"
    assert temporaries(small_disk) == []


def test_audit_log_waits_out_a_full_disk_and_loses_no_committed_row(
    small_disk: Path, caplog: pytest.LogCaptureFixture,
) -> None:
    db = small_disk / "audit.db"
    audit = AuditLog(db)
    audit.BATCH_S = 0.05
    for i in range(50):
        audit.record(row(i))
    deadline = time.monotonic() + 5
    while audit.written < 50 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert audit.written == 50
    filler = fill(small_disk)
    with caplog.at_level(logging.ERROR, logger="vegbot.audit"):
        for i in range(50, 3000):  # far more than the free pages left
            audit.record(row(i))
        time.sleep(1.0)
    assert audit.error is None  # not fatal: the daemon keeps running
    full = [r for r in caplog.records if "disk full" in r.getMessage()]
    assert len(full) == 1  # logged once, not per batch
    ro = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    assert ro.execute("SELECT count(*) FROM objects").fetchone()[0] >= 50  # committed ones
    ro.close()
    filler.unlink()  # room again: the waiting rows go in
    audit.close()
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    tracks = [t for (t,) in con.execute("SELECT track FROM objects ORDER BY id")]
    assert tracks == list(range(3000))
    assert temporaries(small_disk) == []


def test_audit_rows_beyond_what_memory_holds_are_counted_and_logged_once(
    small_disk: Path, caplog: pytest.LogCaptureFixture,
) -> None:
    db = small_disk / "audit.db"
    AuditLog(db).close()
    filler = fill(small_disk)
    audit = AuditLog(db)
    audit.BATCH_S, audit.MAX_WAITING = 0.05, 100
    with caplog.at_level(logging.ERROR, logger="vegbot.audit"):
        for i in range(400):
            audit.record(row(i))
            if i % 50 == 0:
                time.sleep(0.1)  # several batches, each failing on the full disk
        deadline = time.monotonic() + 5
        while audit.dropped < 300 and time.monotonic() < deadline:
            time.sleep(0.02)
    assert audit.dropped == 300 and audit.error is None
    lost = [r for r in caplog.records if "being lost" in r.getMessage()]
    assert len(lost) == 1  # logged when it starts, not per batch
    filler.unlink()
    with caplog.at_level(logging.ERROR, logger="vegbot.audit"):
        audit.close()
    assert any("300 audit rows lost" in r.getMessage() for r in caplog.records)
    tracks = [t for (t,) in sqlite3.connect(db).execute("SELECT track FROM objects ORDER BY id")]
    assert tracks == list(range(300, 400))  # the newest rows are the ones kept


def test_audit_log_starts_on_a_full_disk(small_disk: Path) -> None:
    db = small_disk / "audit.db"
    AuditLog(db).close()
    filler = fill(small_disk)
    audit = AuditLog(db)  # the unit must start, not exit 74
    audit.record(row(1))
    time.sleep(0.8)
    assert audit.error is None and audit.written == 0
    filler.unlink()
    audit.close()
    assert sqlite3.connect(db).execute("SELECT count(*) FROM objects").fetchone()[0] == 1


def small_cfg(**kw: object) -> LearnConfig:
    return replace(LearnConfig(), input_size=32, conv1=4, conv2=8, fc=16, batch=8,
                   memory_per_class=2000, **kw)


def test_learner_skips_checkpoints_on_a_full_disk_and_keeps_serving(
    small_disk: Path, caplog: pytest.LogCaptureFixture,
) -> None:
    from daemon.learn.process import LearnerProcess
    from daemon.learn.trainer import CHECKPOINT

    offered: list[int] = []
    # min_free_mb = 0: no guard, so the writes themselves meet ENOSPC.
    learner = LearnerProcess(small_cfg(checkpoint_every_s=1.0, export_every_s=1.0,
                                       memory_every_s=1.0, min_free_mb=0.0),
                             small_disk, 30.0, deterministic=False,
                             on_model=lambda m, _b: offered.append(m.version))
    rng = np.random.default_rng(0)
    try:
        filler = fill(small_disk, leave=200_000)  # no room for a checkpoint (~0.5 MB)
        with caplog.at_level(logging.INFO, logger="vegbot.learn"):
            for f in range(0, 600, 5):
                learner.label(f, f % 2 == 0, rng.integers(0, 255, (8, 32, 32, 3), np.uint8))
                learner.tick(f, f / 30.0)
                time.sleep(0.01)
            deadline = time.monotonic() + 20
            while learner.stats.checkpoints_skipped < 2 and time.monotonic() < deadline:
                learner.tick(600, 20.0 + time.monotonic())
                time.sleep(0.05)
        assert learner.state == "running"
        assert learner.stats.checkpoints_skipped >= 2 and learner.stats.done > 0
        assert offered, "exports stop reaching inference"
        low = [r for r in caplog.records if "checkpoint skipped" in r.getMessage()]
        assert len(low) == 1  # once, not per checkpoint
        assert temporaries(small_disk) == []
        filler.unlink()
    finally:
        learner.close()  # with room again: the final checkpoint and memory are written
    assert (small_disk / CHECKPOINT).exists() and (small_disk / "memory.pt").exists()
    assert temporaries(small_disk) == []
