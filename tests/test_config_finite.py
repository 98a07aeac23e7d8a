"""Config values the daemon could never run with are refused up front, exit 78, one line naming
the key: NaN and infinities (a NaN passes every range check, since it compares false), both
cameras on one device, and a realtime priority the unit does not grant."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from daemon.config import load_config
from daemon.errors import ConfigError
from firmware_io.config import IoConfig, IoConfigError, check_realtime_grantable

SCENE = """
[belt]
speed_cm_s = 50.0
[cameras]
fps = 30.0
distance_cm = 90.0
px_per_cm = 4.9
[cameras.anterior]
source = "/dev/video0"
[cameras.posterior]
source = "/dev/video2"
[learn]
export_every_s = 10.0
[detect]
freeze_below_cm_s = 3.0
[io]
timeout_ms = 50.0
realtime_priority = 10
"""
VEGBOT = Path(sys.executable).parent / "vegbot"


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "vegbot.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("speed_cm_s = 50.0", "speed_cm_s = nan", "belt.speed_cm_s"),
        ("px_per_cm = 4.9", "px_per_cm = nan", "cameras.px_per_cm"),
        ("fps = 30.0", "fps = nan", "cameras.fps"),
        ("fps = 30.0", "fps = inf", "cameras.fps"),
        ("export_every_s = 10.0", "export_every_s = inf", "learn.export_every_s"),  # no maximum
        ("freeze_below_cm_s = 3.0", "freeze_below_cm_s = +inf", "detect.freeze_below_cm_s"),
        ("distance_cm = 90.0", "distance_cm = -inf", "cameras.distance_cm"),
        ("timeout_ms = 50.0", "timeout_ms = nan", "io.timeout_ms"),
    ],
)
def test_non_finite_numbers_are_refused(tmp_path: Path, old: str, new: str, key: str) -> None:
    with pytest.raises(ConfigError) as e:
        load_config(write(tmp_path, SCENE.replace(old, new)))
    text = str(e.value)
    assert f"{key}: " in text and "is not a finite number" in text and "\n" not in text


def test_check_config_exits_78_naming_the_key(tmp_path: Path) -> None:
    if not VEGBOT.exists():
        pytest.skip("no vegbot console script in this venv")
    cfg = write(tmp_path, SCENE.replace("speed_cm_s = 50.0", "speed_cm_s = nan"))
    r = subprocess.run([str(VEGBOT), "check-config", str(cfg)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 78
    assert r.stderr.strip().count("\n") == 0 and "belt.speed_cm_s: nan is not a finite" in r.stderr


@pytest.mark.parametrize(("a", "p"), [("/dev/video0", "/dev/video0"), ("0", "/dev/video0")])
def test_both_cameras_on_one_device_are_refused(tmp_path: Path, a: str, p: str) -> None:
    text = SCENE.replace('"/dev/video0"', f'"{a}"').replace('"/dev/video2"', f'"{p}"')
    with pytest.raises(ConfigError, match=r"cameras\.posterior\.source: .* same device"):
        load_config(write(tmp_path, text))


def test_a_stable_name_of_the_other_camera_is_the_same_device(tmp_path: Path) -> None:
    # A /dev/v4l/by-id/ name is a symlink to /dev/videoN; /dev/shm stands in for /dev/v4l here.
    link = Path("/dev/shm") / f"vegbot-test-{uuid.uuid4().hex}"
    try:
        link.symlink_to("/dev/video2")
    except OSError as e:
        pytest.skip(f"cannot make a link under /dev/shm: {e}")
    try:
        with pytest.raises(ConfigError, match=r"same device .*\(/dev/video2\)"):
            load_config(write(tmp_path, SCENE.replace('"/dev/video0"', f'"{link}"')))
    finally:
        link.unlink()


def test_recorded_footage_may_be_shared(tmp_path: Path) -> None:
    text = SCENE.replace('"/dev/video0"', '"clip.mp4"').replace('"/dev/video2"', '"clip.mp4"')
    assert load_config(write(tmp_path, text)).cameras.posterior.source == "clip.mp4"


def test_realtime_priority_above_the_limit_is_refused() -> None:
    cfg = IoConfig(realtime_priority=10)
    check_realtime_grantable(cfg, limit=10, privileged=False)
    check_realtime_grantable(cfg, limit=0, privileged=True)  # CAP_SYS_NICE: any priority
    check_realtime_grantable(IoConfig(realtime_priority=0), limit=0, privileged=False)
    with pytest.raises(IoConfigError, match=r"^io\.realtime_priority: 10 is above .*\(5: "):
        check_realtime_grantable(cfg, limit=5, privileged=False)


@pytest.mark.skipif(shutil.which("prlimit") is None or shutil.which("setpriv") is None,
                    reason="needs prlimit and setpriv (util-linux)")
def test_run_under_a_unit_refuses_an_ungranted_priority(tmp_path: Path) -> None:
    """As systemd would start it: INVOCATION_ID set, RLIMIT_RTPRIO = LimitRTPRIO=0 (lowering
    needs no privilege), and no CAP_SYS_NICE (dropped from the bounding set, so not regained
    across exec even as root)."""
    if not VEGBOT.exists():
        pytest.skip("no vegbot console script in this venv")
    cfg = write(tmp_path, SCENE)
    cmd = ["prlimit", "--rtprio=0:0", "setpriv", "--inh-caps=-sys_nice",
           "--bounding-set=-sys_nice", str(VEGBOT), "run", "--config", str(cfg),
           "--state-dir", str(tmp_path)]
    env = {**os.environ, "INVOCATION_ID": "0123456789abcdef"}
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env=env)
    if "setpriv:" in r.stderr or "prlimit:" in r.stderr:
        pytest.skip(r.stderr.strip())
    assert r.returncode == 78, r.stderr
    assert "io.realtime_priority: 10 is above" in r.stderr and str(cfg) in r.stderr
    assert not (tmp_path / "audit.db").exists()  # refused before anything was opened
