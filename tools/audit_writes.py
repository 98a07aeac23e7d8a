"""Bytes the audit log writes per day: AuditLog fed one row per 1/RATE s for 10 minutes of belt,
time-compressed (batches and arrivals K times faster, so rows per commit are as live), on a real
disk; write_bytes of this process from /proc/self/io. Run for the old settings and the new.

    .venv/bin/python tools/audit_writes.py [--rate 1.0] [--batch-s 2.0] [--page 1024]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from daemon.runtime.audit import AuditLog, AuditRow

K = 20.0
BELT_S = 600.0


def write_bytes() -> int:
    for line in Path("/proc/self/io").read_text().splitlines():
        if line.startswith("write_bytes:"):
            return int(line.split()[1])
    raise RuntimeError("no write_bytes in /proc/self/io")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--rate", type=float, default=1.0, help="objects per second of belt")
    ap.add_argument("--batch-s", type=float, default=AuditLog.BATCH_S)
    ap.add_argument("--page", type=int, default=AuditLog.PAGE_SIZE)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(dir="/var/tmp") as tmp:
        AuditLog.BATCH_S, AuditLog.PAGE_SIZE = args.batch_s / K, args.page
        audit = AuditLog(Path(tmp) / "audit.db")
        os.sync()
        before = write_bytes()
        n = int(BELT_S * args.rate)
        for i in range(n):
            audit.record(AuditRow(i, i, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, i, False, False,
                                  time.time(), 0.5, "7"))
            time.sleep(1 / args.rate / K)
        audit.close()
        os.sync()
        w = write_bytes() - before
    print(f"batch {args.batch_s:g} s, page {args.page} B, {args.rate:g} objects/s: {n} rows, "
          f"{w / 1e6:.2f} MB, {w / n:.0f} B a row, {w * 86400 / BELT_S / 1e6:.0f} MB a day")


if __name__ == "__main__":
    main()
