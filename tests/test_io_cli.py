"""`vegbot io status|pulse`: exit codes and one-line errors, against the simulated module."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_io.cli import add_subcommand, main
from firmware_io.modbus_bus import ModbusTcpBus
from firmware_io.simdevice import SimIoDevice
from tests.io_fixtures import pulses, sim

__all__ = ["sim"]
REPO = Path(__file__).resolve().parent.parent


def config(tmp_path: Path, body: str) -> str:
    p = tmp_path / "vegbot.toml"
    p.write_text("[belt]\nspeed_cm_s = 50.0\n\n[io]\n" + body)
    return str(p)


def sim_config(tmp_path: Path, dev: SimIoDevice, extra: str = "") -> str:
    host, port = dev.tcp_address
    return config(tmp_path, f'backend = "tcp"\nhost = "{host}"\nport = {port}\n'
                            f"lanes = [0, 1, 2, 3]\n{extra}")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    ("body", "names"),
    [
        ('backend = "tcp"\nhost = "h"\nlanes = [0]\nbaud = 9600\n', "io.baud: unknown key"),
        ('backend = "tcp"\nhost = "h"\nlanes = [0, 65536]\n',
         "io.lanes[1]: 65536 is out of range 0..65535"),
        ('backend = "tcp"\nhost = "h"\n[[io.lanes]]\ncoil = 4\n[[io.lanes]]\ncoil = 4\n',
         "io.lanes[1].coil: coil 4 is already used by io.lanes[0]"),
        ('backend = "rtu"\nlanes = [0]\n', 'io.device: missing; backend "rtu"'),
        ('backend = "rtu"\ndevice = "/dev/ttyUSB-none"\nlanes = [0]\n',
         "io.device: /dev/ttyUSB-none does not exist"),
    ],
)
@pytest.mark.parametrize("command", [["status"], ["pulse", "--lane", "0"]])
def test_bad_config_is_one_line_and_exit_78(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                            body: str, names: str, command: list[str]) -> None:
    code, out, err = run(capsys, "io", *command, "--config", config(tmp_path, body))
    assert code == 78
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("vegbot: ") and names in err


def test_exit_78_from_the_real_command(tmp_path: Path) -> None:
    path = config(tmp_path, 'backend = "tcp"\nhost = "h"\nlanes = [0, 0]\n')
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-m", "firmware_io.cli", "io", "status", "--config",
                           path], capture_output=True, text=True, env=env, timeout=30)
    assert proc.returncode == 78
    assert proc.stderr.strip().splitlines() == [
        "vegbot: io.lanes[1]: coil 0 is already used by io.lanes[0]; each lane needs its own coil"
    ]


def test_unreachable_module_is_exit_69(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       sim: SimIoDevice) -> None:
    path = sim_config(tmp_path, sim, "timeout_ms = 100\n")
    sim.stop()
    for command in (["status"], ["pulse", "--lane", "1"]):
        code, out, err = run(capsys, "io", *command, "--config", path)
        assert code == 69, err
        assert err.count("\n") == 1 and "unreachable" in err and "Connection refused" in err


def test_status_shows_reachability_round_trip_and_coils(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], sim: SimIoDevice
) -> None:
    bus = ModbusTcpBus(*sim.tcp_address, 1, 0.5)
    bus.connect()
    bus.write_coil(2, True)
    bus.close()
    code, out, err = run(capsys, "io", "status", "--config", sim_config(tmp_path, sim))
    assert code == 0, err
    lines = out.splitlines()
    assert "reachable; read round trip" in lines[0]
    assert [ln.split()[-1] for ln in lines[1:]] == ["off", "off", "ON", "off"]
    assert [e for e in sim.edges() if e[1] == 2] == [sim.edges()[0]]  # status wrote nothing


def test_pulse_fires_one_pulse_of_the_asked_width(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], sim: SimIoDevice
) -> None:
    code, out, err = run(capsys, "io", "pulse", "--lane", "3", "--ms", "60", "--config",
                         sim_config(tmp_path, sim))
    assert code == 0, err
    assert "lane 3 (coil 3) pulsed 60 ms" in out
    (on, off), = pulses(sim.edges(), 3)
    assert abs((off - on) * 1000 - 60) < 15
    assert sim.coils(0, 4) == [False] * 4


def test_pulse_refused_by_the_module_is_exit_76(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], sim: SimIoDevice
) -> None:
    sim.answer_exceptions(2)
    code, _, err = run(capsys, "io", "pulse", "--lane", "0", "--config",
                       sim_config(tmp_path, sim))
    assert code == 76
    assert err.count("\n") == 1 and "exception 2 (illegal data address)" in err


def test_bad_arguments_are_exit_64(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = config(tmp_path, 'backend = "dry-run"\nmax_on_ms = 100\n')
    code, _, err = run(capsys, "io", "pulse", "--lane", "4", "--config", path)
    assert code == 64 and "--lane 4: no such lane; the config has lanes 0..3" in err
    code, _, err = run(capsys, "io", "pulse", "--lane", "0", "--ms", "500", "--config", path)
    assert code == 64 and "(io.max_on_ms)" in err


def test_dry_run_and_sim_backends(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "io", "status", "--config", config(tmp_path, 'backend = "dry-run"'))
    assert code == 0 and out.startswith("dry-run: no module")
    code, out, err = run(capsys, "io", "pulse", "--lane", "1", "--ms", "30", "--config",
                         config(tmp_path, 'backend = "sim"\nlanes = [8, 9]\n'))
    assert code == 0, err
    assert "module saw it" in out


def test_add_subcommand_mounts_io_with_funcs() -> None:
    ap = argparse.ArgumentParser(prog="vegbot")
    add_subcommand(ap.add_subparsers(dest="command"))
    args = ap.parse_args(["io", "pulse", "--config", "x.toml", "--lane", "2", "--ms", "15"])
    assert callable(args.func) and (args.lane, args.ms, args.config) == (2, 15.0, "x.toml")
    assert callable(ap.parse_args(["io", "status", "--config", "x.toml"]).func)
    with pytest.raises(SystemExit):
        ap.parse_args(["io", "pulse", "--config", "x.toml"])  # --lane is required
