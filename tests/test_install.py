"""`tools/install.sh --service` into a temporary root, as on a fresh Debian box: the venv under
/opt/vegbot, the config from the example only if absent, the unit and its [io] drop-in, verified
by `systemd-analyze verify`, enabled (offline: PID 1 is not systemd here); idempotent; and
`--uninstall` that keeps the config and the state directory.

To stay fast the root's venv is made here first with a .pth to this venv's dependencies, and the
installer is told `VEGBOT_PIP_ARGS=--no-deps` (the knob an offline install uses): vegbot itself
is still built and installed from this checkout by the installer."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
INSTALL = REPO / "tools" / "install.sh"

pytestmark = pytest.mark.skipif(
    shutil.which("systemd-analyze") is None or shutil.which("systemctl") is None,
    reason="needs systemd-analyze and systemctl",
)


def _seed_venv(root: Path) -> None:
    venv = root / "opt" / "vegbot" / ".venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    site = subprocess.run(
        [str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()"
         "['purelib'])"], check=True, capture_output=True, text=True).stdout.strip()
    Path(site, "vegbot-test-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")


def _install(root: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "VEGBOT_PIP_ARGS": "--no-deps"}
    return subprocess.run(["bash", str(INSTALL), *args, "--root", str(root)], cwd="/",
                          capture_output=True, text=True, timeout=300, env=env)


def test_service_install_into_a_root(tmp_path: Path) -> None:
    root = tmp_path / "root"
    _seed_venv(root)
    had_build = (REPO / "build").exists()
    r = _install(root, "--service")
    assert r.returncode == 0, r.stdout + r.stderr
    unit = root / "etc/systemd/system/vegbot.service"
    config = root / "etc/vegbot/vegbot.toml"
    assert unit.read_text() == (REPO / "systemd/vegbot.service").read_text()
    assert config.read_text() == (REPO / "systemd/vegbot.toml.example").read_text()
    assert (root / "opt/vegbot/.venv/bin/vegbot").exists()
    assert (root / "opt/vegbot/docs/service.md").exists()  # the unit's Documentation=
    assert f"systemd-analyze verify: {unit} is clean" in r.stdout
    assert had_build or not (REPO / "build").exists()  # built from a copy, not in the checkout
    assert "PID 1 is not systemd" in r.stdout
    wants = root / "etc/systemd/system/multi-user.target.wants/vegbot.service"
    assert wants.is_symlink() and os.readlink(wants) == "/etc/systemd/system/vegbot.service"
    assert not (root / "etc/systemd/system/vegbot.service.d").exists()  # dry-run: no host

    # Second run: the operator's config is kept, and its Modbus TCP host becomes the one
    # address the unit may reach.
    text = config.read_text().replace('backend = "dry-run"', 'backend = "tcp"\nhost = "192.0.2.10"'
                                      '\nlanes = [0, 1]')
    config.write_text(text)
    r = _install(root, "--service")
    assert r.returncode == 0, r.stdout + r.stderr
    assert config.read_text() == text and "exists: kept" in r.stdout
    dropin = root / "etc/systemd/system/vegbot.service.d/io-address.conf"
    assert "[Service]\nIPAddressAllow=192.0.2.10\n" in dropin.read_text()
    assert "is clean" in r.stdout

    # Uninstall: unit, drop-in and /opt/vegbot go; the config and the state stay.
    state = root / "var/lib/private/vegbot"
    state.mkdir(parents=True)
    (state / "audit.db").write_bytes(b"rows")
    r = _install(root, "--uninstall")
    assert r.returncode == 0, r.stdout + r.stderr
    assert not unit.exists() and not dropin.exists() and not wants.exists()
    assert not (root / "opt/vegbot").exists()
    assert config.read_text() == text and (state / "audit.db").read_bytes() == b"rows"


def test_a_unit_that_does_not_verify_stops_the_install(tmp_path: Path) -> None:
    """The verify step can fail: an [io] host the drop-in turns into a bad IPAddressAllow=
    is not possible (it is resolved first), so break the unit's ExecStart instead."""
    root = tmp_path / "root"
    _seed_venv(root)
    assert _install(root, "--service").returncode == 0
    (root / "opt/vegbot/.venv/bin/vegbot").rename(root / "opt/vegbot/.venv/bin/vegbot.moved")
    checkout = tmp_path / "checkout"
    shutil.copytree(REPO, checkout, ignore=shutil.ignore_patterns(".venv", ".git", "*.egg-info",
                                                                  "__pycache__", "build"))
    unit = checkout / "systemd/vegbot.service"
    unit.write_text(unit.read_text().replace("WatchdogSec=10", "WatchdogSec=tenn"))
    env = {**os.environ, "VEGBOT_PIP_ARGS": "--no-deps"}
    r = subprocess.run(["bash", str(checkout / "tools/install.sh"), "--service", "--root",
                        str(root)], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode != 0
    assert "tenn" in r.stderr and "verify complained" in r.stdout


def test_plain_install_is_the_development_set_up() -> None:
    # The README's and CI's `tools/install.sh` (no arguments) must stay the checkout venv.
    text = INSTALL.read_text()
    assert "dev) dev_install ;;" in text and "MODE=dev" in text
    assert ".venv/bin/python -m pip install -q -e '.[dev]'" in text
    r = subprocess.run(["bash", "-n", str(INSTALL)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
