"""Logging to a real journald: systemd-journald started in a private mount namespace with a tmpfs
over /run (and /var/log/journal), so the host's journal is untouched (docs/method.md). Without
journald JournalHandler drops messages silently, so only reading them back proves anything."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from daemon.runtime.logsetup import under_systemd

JOURNALD = "/lib/systemd/systemd-journald"
REPO = Path(__file__).resolve().parents[1]

SCRIPT = r"""
set -e
mount -t tmpfs tmpfs /run
if [ -d /var/log/journal ]; then mount -t tmpfs tmpfs /var/log/journal; fi
mkdir -p /run/systemd/journal
{journald} & JPID=$!
trap 'kill $JPID' EXIT
for i in $(seq 100); do [ -S /run/systemd/journal/socket ] && break; sleep 0.05; done
INVOCATION_ID=0123456789abcdef {python} -c '
import logging
from daemon.runtime.logsetup import setup_logging
assert setup_logging() == "journal"
log = logging.getLogger("vegbot.live")
log.info("object 12 kept", extra={{"TRACK": 12, "REMOVED": 0, "CAMERA": "anterior"}})
log.warning("/dev/video2: camera stopped delivering frames", extra={{"CAMERA": "posterior"}})
'
sleep 0.3
journalctl --no-pager -o verbose SYSLOG_IDENTIFIER=vegbot
"""


def _namespaces_allowed() -> bool:
    if shutil.which("unshare") is None:
        return False
    return subprocess.run(["unshare", "-m", "true"], capture_output=True).returncode == 0


@pytest.mark.skipif(not Path(JOURNALD).exists(), reason="systemd-journald not installed")
@pytest.mark.skipif(not _namespaces_allowed(), reason="unshare -m not permitted here")
def test_structured_fields_reach_the_journal() -> None:
    script = SCRIPT.format(journald=JOURNALD, python=sys.executable)
    r = subprocess.run(
        ["unshare", "-m", "bash", "-c", script],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 0, r.stderr
    out = r.stdout
    for field in ("MESSAGE=object 12 kept", "TRACK=12", "REMOVED=0", "CAMERA=anterior"):
        assert f"    {field}\n" in out, out
    assert "CAMERA=posterior" in out and "PRIORITY=4" in out  # warning -> syslog "warning"
    assert "LOGGER=vegbot.live" in out


def test_outside_systemd_it_is_stderr() -> None:
    assert not under_systemd({})
