"""systemd/vegbot.service passes `systemd-analyze verify` (offline), with nothing on stderr:
verify exits 0 on directives it ignores, so an empty stderr is the real check (docs/method.md)."""

from __future__ import annotations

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
