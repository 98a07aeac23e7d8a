"""Every structured log field in the code is a name journald keeps.

journald stores only fields named [A-Z0-9_] that do not start with "_" and drops the others
without a word (docs/method.md), so a lower-case `extra={"lane": 3}` is lost in production
while every test that reads caplog still passes. This reads the source, so a new log call is
covered too."""

from __future__ import annotations

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
JOURNAL_NAME = re.compile(r"[A-Z0-9][A-Z0-9_]*\Z")


def _extra_keys() -> list[tuple[str, int, str]]:
    found = []
    for root in ("daemon", "firmware_io"):
        for path in sorted((REPO / root).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
            for node in ast.walk(tree):
                if not isinstance(node, ast.Call):
                    continue
                for kw in node.keywords:
                    if kw.arg != "extra":
                        continue
                    assert isinstance(kw.value, ast.Dict), (
                        f"{path}:{node.lineno}: extra= must be a dict literal so its names "
                        "can be checked"
                    )
                    for k in kw.value.keys:
                        assert isinstance(k, ast.Constant), f"{path}:{node.lineno}"
                        found.append((str(path.relative_to(REPO)), node.lineno, str(k.value)))
    return found


def test_every_extra_field_is_a_journald_name() -> None:
    keys = _extra_keys()
    assert len(keys) > 20  # the scan found the log calls (firmware_io alone has a dozen)
    bad = [f"{p}:{n}: {k!r}" for p, n, k in keys if not JOURNAL_NAME.match(k)]
    assert not bad, "journald drops these field names: " + ", ".join(bad)


def test_the_check_catches_a_lower_case_name() -> None:
    assert not JOURNAL_NAME.match("io_event") and not JOURNAL_NAME.match("_PID")
    assert JOURNAL_NAME.match("IO_EVENT") and JOURNAL_NAME.match("T_MONO")
