"""`vegbot audit`: the audit log for an operator — recent objects, hourly counts, the models that
served, a CSV export — read-only, while the daemon runs."""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from datetime import datetime
from pathlib import Path

from daemon.errors import EX_USAGE, VegbotError
from daemon.runtime import auditquery as q

DEFAULT_STATE = "/var/lib/vegbot"
_RELATIVE = re.compile(r"^(\d+(?:\.\d+)?)([smhdw])$")
_UNIT_S = {"s": 1, "m": 60, "h": 3600, "d": 86400, "w": 604800}


class AuditUsageError(VegbotError):
    exit_code = EX_USAGE


def parse_time(text: str, now: float | None = None) -> float:
    """"now", a span back from now ("90m", "24h", "7d"), or a local ISO date/time
    ("2026-12-14", "2026-12-14T08:00", with an offset if given)."""
    now = time.time() if now is None else now
    if text == "now":
        return now
    m = _RELATIVE.match(text)
    if m:
        return now - float(m.group(1)) * _UNIT_S[m.group(2)]
    try:
        return datetime.fromisoformat(text).timestamp()
    except ValueError:
        raise AuditUsageError(
            f"{text!r}: not a time; use now, 24h / 7d / 90m back, or 2026-12-14[T08:00]"
        ) from None


def _when(ts: float | None) -> str:
    if ts is None:
        return "-"
    return datetime.fromtimestamp(ts).astimezone().isoformat(timespec="seconds")


def add_subcommand(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "audit",
        help="read the audit log: last objects, counts per hour, models served, CSV export",
        description="Read the audit log (STATE_DIR/audit.db) without SQL, read-only, also while "
        "the daemon runs. Times: now, a span back (90m, 24h, 7d), or a local date/time "
        "(2026-12-14, 2026-12-14T08:00).",
    )
    p.add_argument("--db", help="the audit log (default: STATE_DIR/audit.db)")
    p.add_argument("--state-dir", help=f"default $STATE_DIRECTORY or {DEFAULT_STATE}")
    p.add_argument("--threshold", type=float, default=0.5,
                   help="p_remove at or above this counts as predicted remove (default 0.5)")
    what = p.add_subparsers(dest="audit_command", metavar="{last,hourly,models,export}",
                            required=True)
    w = what.add_parser("last", help="the last N objects, newest first")
    w.add_argument("-n", type=int, default=20)
    for name, text, since in (
        ("hourly", "objects, removed, predicted, predicted remove, fired, audited, jet misses, "
         "per hour", "24h"),
        ("models", "the model versions that served, with their agreement with the workers",
         "7d"),
        ("export", "every row of a time range as CSV", None),
    ):
        w = what.add_parser(name, help=text)
        w.add_argument("--since", default=since, help=f"default {since or 'the first row'}")
        w.add_argument("--until", default=None, help="default now")
        if name == "export":
            w.add_argument("--out", default="-", help="CSV file (default: stdout)")
    p.set_defaults(func=cmd_audit)


def _db_path(args: argparse.Namespace) -> Path:
    if args.db:
        return Path(args.db)
    state = args.state_dir or os.environ.get("STATE_DIRECTORY", "").split(":")[0]
    return Path(state or DEFAULT_STATE) / "audit.db"


def cmd_audit(args: argparse.Namespace) -> int:
    since = parse_time(args.since) if getattr(args, "since", None) else None
    until = parse_time(args.until) if getattr(args, "until", None) else None
    if args.audit_command == "last" and args.n < 1:
        raise AuditUsageError(f"-n {args.n}: must be 1 or more")
    con = q.open_readonly(_db_path(args))
    try:
        if args.audit_command == "last":
            return _last(con, args.n)
        if args.audit_command == "hourly":
            return _hourly(con, since, until, args.threshold)
        if args.audit_command == "models":
            return _models(con, since, until, args.threshold)
        return _export(con, since, until, args.out)
    finally:
        con.close()


def _last(con: q.sqlite3.Connection, n: int) -> int:
    print(f"{'labelled':25} {'run':>4} {'track':>6} {'removed':>7} {'p_remove':>8} "
          f"{'model':>6} {'fired':>5}")
    for r in q.last(con, n):
        p = "-" if r["prediction"] is None else f"{r['prediction']:.3f}"
        fired = "-" if r["fired"] is None else str(r["fired"])
        print(f"{_when(r['labelled_at']):25} {r['run']:>4} {r['track']:>6} "
              f"{'yes' if r['removed'] else 'no':>7} {p:>8} {r['model_version'] or '-':>6} "
              f"{fired:>5}")
    return 0


def _hourly(con: q.sqlite3.Connection, since: float | None, until: float | None,
            threshold: float) -> int:
    print(f"{'hour':25} {'objects':>8} {'removed':>8} {'predicted':>9} {'pred_rm':>8} "
          f"{'fired':>6} {'audited':>7} {'jet_miss':>8}")
    for h in q.hourly(con, since, until, threshold):
        print(f"{_when(h.start):25} {h.objects:>8} {h.removed:>8} {h.predicted:>9} "
              f"{h.predicted_remove:>8} {h.fired:>6} {h.audited:>7} {h.jet_misses:>8}")
    return 0


def _models(con: q.sqlite3.Connection, since: float | None, until: float | None,
            threshold: float) -> int:
    print(f"{'model':>6} {'objects':>8} {'agreement':>9}  {'first':25} {'last':25}")
    for m in q.models(con, since, until, threshold):
        agree = "-" if m.agreement is None else f"{m.agreement:.1%}"
        print(f"{m.version:>6} {m.objects:>8} {agree:>9}  {_when(m.first):25} {_when(m.last):25}")
    return 0


def _export(con: q.sqlite3.Connection, since: float | None, until: float | None,
            out: str) -> int:
    if out == "-":
        n = q.export_csv(con, sys.stdout, since, until)
    else:
        with open(out, "w", encoding="utf-8", newline="") as f:
            n = q.export_csv(con, f, since, until)
    print(f"{n} rows", file=sys.stderr)
    return 0
