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
# firmware_io: a link episode logged in this process, and a dry-run coil write logged inside
# the I/O process and re-emitted here (the path every I/O-process record takes).
from firmware_io.config import IoConfig
from firmware_io.linkstate import LinkMonitor
from firmware_io.outputs import open_outputs
link = LinkMonitor("tcp 192.0.2.1:502", 0.02, 2.0)
link.link_failed(1.0, "connection refused")
link.link_ok(1.5)
out = open_outputs(IoConfig(backend="dry-run", writer="process", lanes=(7,)))
assert out.wait_ready(10)
out.pulse(0, ms=5)
assert out.wait_idle(10)
out.close()
# A camera lost and reopened (ReopeningCamera over a stand-in opener: no webcam here).
import numpy as np
from daemon.errors import SourceError
from daemon.sources.reopen import ReopeningCamera
from daemon.sources.source import Frame, FrameSource, SourceStats
class Cam(FrameSource):
    def __init__(self, path, fps):
        self.name, self.stats, self.t0 = path, SourceStats(), 0.0
    def __iter__(self):
        yield Frame(0, 0.0, np.zeros((2, 2, 3), np.uint8))
        raise SourceError(self.name + ": camera stopped delivering frames (unplugged?)")
    def describe(self):
        return self.name
cam = ReopeningCamera("/dev/video2", 30.0, camera="posterior", opener=Cam, roots=(),
                      backoff_min_s=0.01)
it = iter(cam)
next(it), next(it)
cam.close()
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
    # firmware_io's fields, from this process and from the I/O process (journald would drop
    # lower-case names without a word).
    for field in ("IO_EVENT=outage_start", "IO_TARGET=tcp 192.0.2.1:502",
                  "IO_ERROR=connection refused", "IO_EVENT=outage_end", "IO_ATTEMPTS=1",
                  "COIL=7", "VALUE=1", "VALUE=0", "LOGGER=vegbot.io.dryrun"):
        assert f"    {field}\n" in out, field
    assert "    IO_PID=" in out and "    IO_OUTAGE_S=0.5\n" in out
    # Which camera went, by which name it is reopened, and that it came back.
    for field in ("CAMERA_EVENT=gone", "CAMERA_EVENT=back", "DEVICE=/dev/video2",
                  "LOGGER=vegbot.camera"):
        assert f"    {field}\n" in out, field
    assert "    OUTAGE_S=" in out


def test_outside_systemd_it_is_stderr() -> None:
    assert not under_systemd({})
