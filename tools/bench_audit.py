"""How fast `vegbot audit` answers on a big audit log: builds N synthetic rows with the writer's
real schema (daemon/runtime/audit.py, its labelled_at index included) at a given object rate, then
times each query of daemon/runtime/auditquery.py, with and without the index.

    python tools/bench_audit.py --rows 5000000 --db /tmp/bench_audit.db

A year at 2 objects/s is 63M rows; the time-range queries read only the range through the index,
so their cost follows the rows in the range, not the size of the log (the full-scan lines show
what grows with it)."""

from __future__ import annotations

import argparse
import io
import random
import sqlite3
import time
from pathlib import Path

from daemon.runtime import auditquery as q
from daemon.runtime.audit import SCHEMA

T0 = 1_767_225_600.0  # 2026-01-01


def build(path: Path, rows: int, rate: float, seed: int = 0) -> None:
    rnd = random.Random(seed)
    con = sqlite3.connect(path)
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA synchronous=OFF")
    con.executescript(SCHEMA)
    con.execute("INSERT INTO runs (id, started, config, pid) VALUES (1, ?, 'bench', 0)", (T0,))

    def gen():  # type: ignore[no-untyped-def]
        for i in range(rows):
            t = T0 + i / rate
            removed = rnd.random() < 0.14
            model = None if i < 500 else str(1 + i // 40_000)
            pred = None if model is None else (0.9 if removed else 0.1) + rnd.uniform(-0.09, 0.09)
            yield (1, i + 1, None if removed else i + 1, 0.0, 1.0, 10.0, 0.5, 3.0, 2.5, 2,
                   int(removed), 0, t, pred, model, None)

    with con:
        con.executemany(
            "INSERT INTO objects (run, track, posterior_track, first_t, last_t, mark_cm, "
            "across_cm, radius_cm, label_t, label_frame, removed, moved, labelled_at, "
            "prediction, model_version, fired) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
            gen(),
        )
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()


def timed(label: str, fn, repeat: int = 3) -> None:  # type: ignore[no-untyped-def]
    # Wall time and this process' CPU time: on a shared, loaded machine the CPU time is the
    # steadier figure of what the query costs.
    best, best_cpu = float("inf"), float("inf")
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t)
        best_cpu = min(best_cpu, time.process_time() - c)
    n = len(out) if hasattr(out, "__len__") else out
    print(f"  {label:40} {best * 1000:9.1f} ms wall {best_cpu * 1000:9.1f} ms cpu  ({n} rows)")


def queries(con: sqlite3.Connection, end: float) -> None:
    day, hour = end - 86400, end - 3600
    timed("last 20 objects", lambda: q.last(con, 20))
    timed("hourly, last 24 h", lambda: q.hourly(con, day, end))
    timed("models, last 24 h", lambda: q.models(con, day, end))
    timed("export CSV, last hour", lambda: q.export_csv(con, io.StringIO(), hour, end))
    timed("export CSV, last 24 h", lambda: q.export_csv(con, io.StringIO(), day, end), 1)
    timed("hourly, whole log (full scan)", lambda: q.hourly(con, None, None), 1)
    timed("models, whole log (full scan)", lambda: q.models(con, None, None), 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=5_000_000)
    ap.add_argument("--rate", type=float, default=2.0, help="objects per second (default 2)")
    ap.add_argument("--db", default="/tmp/bench_audit.db")
    args = ap.parse_args()
    path = Path(args.db)
    if not path.exists():
        t = time.perf_counter()
        build(path, args.rows, args.rate)
        print(f"built {args.rows} rows in {time.perf_counter() - t:.0f} s")
    print(f"{path}: {path.stat().st_size / 1e6:.0f} MB")
    end = T0 + args.rows / args.rate
    con = q.open_readonly(path)
    print("with the labelled_at index:")
    queries(con, end)
    con.close()
    nix = path.with_suffix(".noindex.db")
    nix.write_bytes(path.read_bytes())
    rw = sqlite3.connect(nix)
    rw.execute("DROP INDEX objects_labelled_at")
    rw.commit()
    rw.close()
    con = q.open_readonly(nix)
    print("without it:")
    timed("hourly, last 24 h", lambda: q.hourly(con, end - 86400, end), 1)
    timed("export CSV, last hour", lambda: q.export_csv(con, io.StringIO(), end - 3600, end), 1)
    con.close()
    nix.unlink()


if __name__ == "__main__":
    main()
