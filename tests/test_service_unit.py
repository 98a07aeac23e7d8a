"""systemd/vegbot.service passes `systemd-analyze verify` (offline), with nothing on stderr:
verify exits 0 on directives it ignores, so an empty stderr is the real check (docs/method.md)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

UNIT = Path(__file__).resolve().parent.parent / "systemd" / "vegbot.service"
INSTALLED = "/opt/vegbot/.venv/bin/vegbot"

needs_analyze = pytest.mark.skipif(
    shutil.which("systemd-analyze") is None, reason="systemd-analyze not installed"
)


def _copy(tmp_path: Path, replace: dict[str, str] | None = None) -> Path:
    """The unit with ExecStart pointed at this venv's vegbot (verify needs the binary to exist)."""
    vegbot = Path(sys.executable).parent / "vegbot"
    if not vegbot.exists():
        pytest.skip(f"{vegbot}: no vegbot console script in this venv")
    text = UNIT.read_text().replace(f"ExecStart={INSTALLED}", f"ExecStart={vegbot}")
    for old, new in (replace or {}).items():
        assert old in text
        text = text.replace(old, new)
    out = tmp_path / "vegbot.service"
    out.write_text(text)
    return out


def _verify(unit: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, timeout=30
    )


@needs_analyze
def test_unit_verifies_clean(tmp_path: Path) -> None:
    r = _verify(_copy(tmp_path))
    assert r.returncode == 0 and r.stderr == "", r.stderr


@needs_analyze
def test_verify_catches_an_ignored_directive(tmp_path: Path) -> None:
    # Proves the check above can fail: a typo'd value is "ignored" with exit 0 but not silently.
    r = _verify(_copy(tmp_path, {"WatchdogSec=10": "WatchdogSec=tenn"}))
    assert r.returncode == 0 and "ignoring: tenn" in r.stderr, r.stderr


def test_unit_declares_the_contract() -> None:
    lines = set(UNIT.read_text().splitlines())
    for needed in (
        "Type=notify",
        "Restart=on-failure",
        "RestartPreventExitStatus=78",
        "StateDirectory=vegbot",
        "SupplementaryGroups=video dialout",
        "ProtectSystem=strict",
        "NoNewPrivileges=yes",
        "PrivateTmp=yes",
        f"ExecStart={INSTALLED} run --config /etc/vegbot/vegbot.toml --state-dir /var/lib/vegbot",
    ):
        assert needed in lines, needed
    assert any(line.startswith("WatchdogSec=") for line in lines)


def test_unit_survives_a_pulled_cable() -> None:
    """A camera missing at start exits 66 and is restarted: never a start limit that would leave
    the unit failed for good (a camera lost while running is reopened in process)."""
    lines = UNIT.read_text().splitlines()
    assert "StartLimitIntervalSec=0" in lines
    assert not any(line.startswith("StartLimitBurst=") for line in lines)
    assert "Restart=on-failure" in lines and "RestartPreventExitStatus=78" in lines


@needs_analyze
def test_security_exposure_at_most_1_5(tmp_path: Path) -> None:
    r = subprocess.run(
        ["systemd-analyze", "security", "--offline=yes", str(UNIT)],
        capture_output=True, text=True, timeout=60,
    )
    m = re.search(r"Overall exposure level for vegbot\.service: (\d+\.\d)", r.stdout)
    if m is None:
        pytest.skip(f"this systemd-analyze has no offline security: {r.stderr.strip()[:200]}")
    assert float(m.group(1)) <= 1.5, r.stdout
    for needed in ("PrivateMounts=yes", "IPAddressDeny=any", "SystemCallFilter=~@privileged"):
        assert needed in UNIT.read_text().splitlines(), needed


@needs_analyze
def test_unit_with_the_io_dropin_verifies_clean(tmp_path: Path) -> None:
    unit = _copy(tmp_path)
    dropin = tmp_path / "vegbot.service.d"
    dropin.mkdir()
    (dropin / "io-address.conf").write_text("[Service]\nIPAddressAllow=192.0.2.10\n")
    r = _verify(unit)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    (dropin / "io-address.conf").write_text("[Service]\nIPAddressAllow=modbus-host\n")
    r = _verify(unit)  # the drop-in is read: a host name is not an address
    assert "modbus-host" in r.stderr, r.stderr


def test_example_priority_is_granted_by_the_unit() -> None:
    """io.realtime_priority above LimitRTPRIO is refused at start (exit 78): the shipped pair
    must agree."""
    from daemon.config import load_config

    limit = [int(line.split("=", 1)[1]) for line in UNIT.read_text().splitlines()
             if line.startswith("LimitRTPRIO=")]
    cfg = load_config(UNIT.parent / "vegbot.toml.example")
    assert limit and cfg.io is not None and 0 < cfg.io.realtime_priority <= limit[0]
