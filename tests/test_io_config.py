"""The [io] table: defaults, both lane forms, and one-line errors naming the key."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import pytest

from firmware_io.config import IoConfig, IoConfigError, load_io_config, parse_io_config


def err(table: dict[str, Any], **kw: Any) -> str:
    with pytest.raises(IoConfigError) as ei:
        parse_io_config(table, **kw)
    text = str(ei.value)
    assert "\n" not in text
    return text


def test_dry_run_alone_gets_defaults() -> None:
    cfg = parse_io_config({"backend": "dry-run"})
    assert cfg == IoConfig(backend="dry-run")
    assert cfg.lanes == (0, 1, 2, 3)
    assert parse_io_config({}).backend == "dry-run"


def test_full_tcp_table_from_toml() -> None:
    doc = tomllib.loads("""
    [io]
    backend = "tcp"
    host = "192.168.1.50"
    port = 5020
    unit_id = 3
    timeout_ms = 40
    pulse_ms = 25.5
    valve_response_ms = 12
    max_on_ms = 300
    max_duty = 0.25
    duty_window_s = 2
    reconnect_min_ms = 10
    reconnect_max_ms = 1000
    [[io.lanes]]
    coil = 16
    name = "left"
    [[io.lanes]]
    coil = 17
    """)
    cfg = parse_io_config(doc["io"])
    assert (cfg.host, cfg.port, cfg.unit_id) == ("192.168.1.50", 5020, 3)
    assert cfg.lanes == (16, 17)
    assert cfg.lane_name(0) == "left" and cfg.lane_name(1) == "lane 1"
    assert cfg.timeout_s == pytest.approx(0.04)
    assert cfg.pulse_ms == 25.5 and isinstance(cfg.max_on_ms, float)


def test_rtu_table() -> None:
    cfg = parse_io_config({"backend": "rtu", "device": "/dev/ttyUSB0", "baudrate": 115200,
                           "parity": "N", "stopbits": 2, "lanes": [0, 1]})
    assert (cfg.device, cfg.baudrate, cfg.parity, cfg.stopbits) == ("/dev/ttyUSB0", 115200,
                                                                     "N", 2)
    assert "rtu /dev/ttyUSB0 115200 N2" in cfg.target()


@pytest.mark.parametrize(
    ("table", "expect"),
    [
        ({"backend": "tcp", "host": "h", "lanes": [0], "hots": 1},
         'io.hots: unknown key; did you mean "host"?'),
        ({"backend": "tcp", "host": "h", "lanes": [0, 1, 70000]},
         "io.lanes[2]: 70000 is out of range 0..65535"),
        ({"backend": "tcp", "host": "h", "lanes": [{"coil": 1}, {"coil": 2}, {"coil": 70000}]},
         "io.lanes[2].coil: 70000 is out of range 0..65535"),
        ({"backend": "tcp", "host": "h", "lanes": [3, 4, 3]},
         "io.lanes[2]: coil 3 is already used by io.lanes[0]"),
        ({"backend": "tcp", "host": "h", "lanes": [{"coil": 5}, {"coil": 5}]},
         "io.lanes[1].coil: coil 5 is already used by io.lanes[0]"),
        ({"backend": "rtu", "lanes": [0]}, 'io.device: missing; backend "rtu" needs'),
        ({"backend": "modbus"}, 'io.backend: "modbus" (a string) is not one of "tcp"'),
        ({"backend": "tcp", "lanes": [0]}, 'io.host: missing; backend "tcp"'),
        ({"backend": "tcp", "host": "h"}, 'io.lanes: missing; backend "tcp" drives real'),
        ({"port": "502"}, 'io.port: "502" (a string) is not an integer 1..65535'),
        ({"port": True}, "io.port: true (a boolean) is not an integer"),
        ({"port": 0}, "io.port: 0 is out of range 1..65535"),
        ({"timeout_ms": 0.5}, "io.timeout_ms: 0.5 is out of range 1..10000"),
        ({"max_duty": 0}, "io.max_duty: 0 is out of range (0..1"),
        ({"max_duty": 1.5}, "io.max_duty: 1.5 is out of range (0..1"),
        ({"parity": "X"}, 'io.parity: "X" (a string) is not one of "N", "E", "O"'),
        ({"baudrate": 12345}, "io.baudrate: 12345 is not one of 1200"),
        ({"backend": "rtu", "device": "/dev/x", "lanes": [0], "unit_id": 0},
         "io.unit_id: 0 is out of range 1..247"),
        ({"pulse_ms": 500, "max_on_ms": 100}, "io.pulse_ms: 500 is longer than io.max_on_ms"),
        ({"reconnect_min_ms": 100, "reconnect_max_ms": 50}, "io.reconnect_max_ms: 50 is below"),
        ({"lanes": []}, "io.lanes: an array is not a non-empty array"),
        ({"lanes": [{"coil": 1, "colour": "red"}]}, "io.lanes[0].colour: unknown key"),
        ({"lanes": [{"name": "x"}]}, "io.lanes[0].coil: missing"),
        ({"lanes": ["0"]}, 'io.lanes[0]: "0" (a string) is not a coil address'),
    ],
)
def test_bad_table_names_the_key(table: dict[str, Any], expect: str) -> None:
    assert expect in err(table)


def test_where_prefixes_every_key() -> None:
    assert err({"port": -1}, ).startswith("io.port:")
    with pytest.raises(IoConfigError, match=r"^plant\.io\.port: -1"):
        parse_io_config({"port": -1}, "plant.io")


def test_sim_allows_port_zero_for_a_free_port() -> None:
    assert parse_io_config({"backend": "sim"}).port == 0
    assert parse_io_config({"backend": "tcp", "host": "h", "lanes": [0]}).port == 502


def test_check_paths_needs_an_existing_character_device(tmp_path: Path) -> None:
    table = {"backend": "rtu", "device": str(tmp_path / "ttyUSB9"), "lanes": [0]}
    parse_io_config(table)  # form only: fine
    assert "ttyUSB9 does not exist" in err(table, check_paths=True)
    (tmp_path / "plain").write_text("")
    table["device"] = str(tmp_path / "plain")
    assert "is not a character device" in err(table, check_paths=True)
    table["device"] = "/dev/null"
    assert parse_io_config(table, check_paths=True).device == "/dev/null"


def test_load_io_config_reports_file_and_syntax(tmp_path: Path) -> None:
    with pytest.raises(IoConfigError, match="config file not found"):
        load_io_config(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[io\nbackend = 1\n")
    with pytest.raises(IoConfigError, match="not valid TOML"):
        load_io_config(bad)
    ok = tmp_path / "ok.toml"
    ok.write_text('[belt]\nspeed_cm_s = 50.0\n[io]\nbackend = "sim"\nlanes = [4, 5]\n')
    assert load_io_config(ok).lanes == (4, 5)


def test_pymodbus_is_imported_only_inside_firmware_io() -> None:
    root = Path(__file__).resolve().parent.parent
    offenders = []
    for path in root.rglob("*.py"):
        rel = path.relative_to(root)
        if rel.parts[0] in (".venv", "firmware_io") or rel.name == Path(__file__).name:
            continue
        text = path.read_text(encoding="utf-8", errors="replace")
        if "import pymodbus" in text or "from pymodbus" in text:
            offenders.append(str(rel))
    assert offenders == []
