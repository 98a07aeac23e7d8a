"""The `[io]` table of the TOML config, checked strictly.

A typo in a key or a coil address off by one drives the wrong valve, so every key is known,
typed and bounded, and every error is one line that names the key, the value and what is
allowed (the daemon prints it and exits 78, EX_CONFIG).
"""

from __future__ import annotations

import os
import stat
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from checkedtoml import Table, TableError, load_toml, num
from checkedtoml import describe as _describe

BACKENDS = ("tcp", "rtu", "dry-run", "sim")
WRITERS = ("process", "thread")
WATCHDOGS = ("none", "wago")
PARITIES = ("N", "E", "O")
BAUDRATES = (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)
MAX_COIL = 65535
# Lanes used when a config names none; only for backends that drive no real valve.
DEFAULT_LANES = (0, 1, 2, 3)


class IoConfigError(TableError):
    """A bad `[io]` table; str() is one line naming the key."""


@dataclass(frozen=True)
class IoConfig:
    backend: str = "dry-run"
    # "process": the writer thread runs in its own small I/O process, out of reach of this
    # process' GIL and of its death; "thread": inside this process (tests, tools).
    writer: str = "process"
    host: str = "127.0.0.1"
    port: int = 502
    device: str | None = None
    baudrate: int = 19200
    parity: str = "E"
    stopbits: int = 1
    unit_id: int = 1
    timeout_ms: float = 50.0
    pulse_ms: float = 30.0
    valve_response_ms: float = 10.0
    max_on_ms: float = 250.0
    max_duty: float = 0.5
    duty_window_s: float = 1.0
    reconnect_min_ms: float = 20.0
    reconnect_max_ms: float = 2000.0
    # A read of one lane's coil after this long without traffic: feeds the module's own
    # communication watchdog on an idle belt, and finds a dead link before a pulse needs it.
    keepalive_ms: float = 500.0
    # SCHED_FIFO priority for the writer thread, 0 = the normal scheduler. Needs CAP_SYS_NICE
    # (systemd: AmbientCapabilities=CAP_SYS_NICE); without it a warning, and it runs normal.
    realtime_priority: int = 0
    # The module's own communication watchdog, armed and checked at every connect
    # (firmware_io/watchdog.py): "wago" (registers 0x1000...), or "none".
    watchdog: str = "none"
    watchdog_ms: float = 200.0
    lanes: tuple[int, ...] = DEFAULT_LANES
    lane_names: tuple[str, ...] = ()

    @property
    def timeout_s(self) -> float:
        return self.timeout_ms / 1000.0

    def lane_name(self, lane: int) -> str:
        if lane < len(self.lane_names) and self.lane_names[lane]:
            return self.lane_names[lane]
        return f"lane {lane}"

    def target(self) -> str:
        """Where the coils are, in words, for logs and the CLI."""
        if self.backend == "tcp":
            return f"tcp {self.host}:{self.port}"
        if self.backend == "rtu":
            return (
                f"rtu {self.device} {self.baudrate} {self.parity}{self.stopbits} "
                f"unit {self.unit_id}"
            )
        if self.backend == "sim":
            return f"sim {self.host}:{self.port or 'free port'}"
        return "dry-run"


class _IoTable(Table):
    error = IoConfigError


def _lane(item: Any, key: str) -> tuple[int, str]:
    """One lane: a bare coil address, or a table {coil = N, name = "..."}."""
    if isinstance(item, Mapping):
        r = _IoTable(item, key)
        if not r.has("coil"):
            raise IoConfigError(f"{key}.coil: missing; each lane needs its coil address 0..65535")
        coil = r.number("coil", 0, 0, MAX_COIL, integer=True)
        name = r.string("name", "", "a non-empty string") or ""
        r.check_unused()
        return coil, name
    if isinstance(item, bool) or not isinstance(item, int):
        raise IoConfigError(
            f"{key}: {_describe(item)} is not a coil address 0..{MAX_COIL} or a table with coil ="
        )
    if not 0 <= item <= MAX_COIL:
        raise IoConfigError(f"{key}: {item} is out of range 0..{MAX_COIL}")
    return item, ""


def _lanes(r: Table, backend: str) -> tuple[tuple[int, ...], tuple[str, ...]]:
    value = r.raw("lanes", None)
    key = r.key("lanes")
    if value is None:
        if backend in ("tcp", "rtu"):
            raise IoConfigError(
                f'{key}: missing; backend "{backend}" drives real valves, so list each '
                "lane's coil address, e.g. lanes = [0, 1, 2, 3]"
            )
        return DEFAULT_LANES, ()
    if not isinstance(value, list) or not value:
        raise IoConfigError(f"{key}: {_describe(value)} is not a non-empty array of coil addresses")
    coils: list[int] = []
    names: list[str] = []
    first_use: dict[int, int] = {}
    for i, item in enumerate(value):
        coil, name = _lane(item, f"{key}[{i}]")
        if coil in first_use:
            sub = ".coil" if isinstance(item, Mapping) else ""
            raise IoConfigError(
                f"{key}[{i}]{sub}: coil {coil} is already used by {key}[{first_use[coil]}]; "
                "each lane needs its own coil"
            )
        first_use[coil] = i
        coils.append(coil)
        names.append(name)
    return tuple(coils), tuple(names) if any(names) else ()


def parse_io_config(
    table: Mapping[str, Any], where: str = "io", *, check_paths: bool = False
) -> IoConfig:
    """Check the `[io]` table and return an IoConfig; raise IoConfigError (one line).

    check_paths also requires the serial device to exist now, as a character device; the
    CLI asks for that, a daemon that must ride out a late USB adapter may not.
    """
    r = _IoTable(table, where)
    d = IoConfig()
    backend = r.choice("backend", d.backend, BACKENDS)
    host = r.string("host", "127.0.0.1", "a host name or IP address")
    if backend == "tcp" and not r.has("host"):
        raise IoConfigError(f'{r.key("host")}: missing; backend "tcp" needs the module\'s address')
    port_lo = 0 if backend == "sim" else 1  # 0 = any free port, only for the simulator
    port = r.number("port", 0 if backend == "sim" else 502, port_lo, 65535, integer=True)
    device = r.string("device", None, "a serial device path such as /dev/ttyUSB0")
    if backend == "rtu" and device is None:
        raise IoConfigError(
            f'{r.key("device")}: missing; backend "rtu" needs the serial device path, '
            'e.g. "/dev/serial/by-id/usb-FTDI_..." or "/dev/ttyUSB0"'
        )
    if check_paths and backend == "rtu" and device is not None:
        _check_serial_path(r.key("device"), device)
    # Unit 0 is the RTU broadcast address: nothing answers it, so no write could be confirmed.
    unit_hi = 247 if backend == "rtu" else 255
    cfg = IoConfig(
        backend=backend,
        writer=r.choice("writer", d.writer, WRITERS),
        host=host or "127.0.0.1",
        port=port,
        device=device,
        baudrate=r.choice("baudrate", d.baudrate, BAUDRATES),
        parity=r.choice("parity", d.parity, PARITIES),
        stopbits=r.choice("stopbits", d.stopbits, (1, 2)),
        unit_id=r.number("unit_id", d.unit_id, 1 if backend == "rtu" else 0, unit_hi,
                         integer=True),
        timeout_ms=r.number("timeout_ms", d.timeout_ms, 1, 10_000),
        valve_response_ms=r.number("valve_response_ms", d.valve_response_ms, 0, 1000),
        max_on_ms=r.number("max_on_ms", d.max_on_ms, 1, 60_000),
        pulse_ms=r.number("pulse_ms", d.pulse_ms, 1, 60_000),
        max_duty=r.number("max_duty", d.max_duty, 0, 1, lo_open=True),
        duty_window_s=r.number("duty_window_s", d.duty_window_s, 0.01, 3600),
        reconnect_min_ms=r.number("reconnect_min_ms", d.reconnect_min_ms, 1, 60_000),
        reconnect_max_ms=r.number("reconnect_max_ms", d.reconnect_max_ms, 1, 600_000),
        keepalive_ms=r.number("keepalive_ms", d.keepalive_ms, 0, 60_000),
        realtime_priority=r.number("realtime_priority", d.realtime_priority, 0, 99,
                                   integer=True),
        watchdog=r.choice("watchdog", d.watchdog, WATCHDOGS),
        watchdog_ms=r.number("watchdog_ms", d.watchdog_ms, 100, 25_500),
    )
    lanes, names = _lanes(r, backend)
    r.check_unused()
    _check_relations(r, cfg)
    return replace(cfg, lanes=lanes, lane_names=names)


def _check_relations(r: Table, cfg: IoConfig) -> None:
    if cfg.pulse_ms > cfg.max_on_ms:
        raise IoConfigError(
            f"{r.key('pulse_ms')}: {num(cfg.pulse_ms)} is longer than "
            f"{r.key('max_on_ms')} = {num(cfg.max_on_ms)}; a pulse would always be cut"
        )
    if cfg.watchdog != "none":
        _check_watchdog(r, cfg)
    if cfg.reconnect_max_ms < cfg.reconnect_min_ms:
        raise IoConfigError(
            f"{r.key('reconnect_max_ms')}: {num(cfg.reconnect_max_ms)} is below "
            f"{r.key('reconnect_min_ms')} = {num(cfg.reconnect_min_ms)}"
        )


def _check_watchdog(r: Table, cfg: IoConfig) -> None:
    """The watchdog bounds a coil's on-time when the host dies mid-pulse to pulse_ms +
    watchdog_ms, and must never expire on a healthy idle link (two keepalives per period)."""
    wd = r.key("watchdog_ms")
    if cfg.backend == "dry-run":
        raise IoConfigError(f'{r.key("watchdog")}: backend "dry-run" has no module watchdog')
    if cfg.watchdog_ms % 100:
        raise IoConfigError(f"{wd}: {num(cfg.watchdog_ms)} is not a multiple of 100 ms")
    if cfg.pulse_ms + cfg.watchdog_ms > cfg.max_on_ms:
        raise IoConfigError(
            f"{wd}: {num(cfg.watchdog_ms)} + pulse_ms {num(cfg.pulse_ms)} is more than "
            f"max_on_ms {num(cfg.max_on_ms)}: a host that dies mid-pulse could leave it on longer"
        )
    if not 0 < cfg.keepalive_ms <= cfg.watchdog_ms / 2:
        raise IoConfigError(
            f"{r.key('keepalive_ms')}: {num(cfg.keepalive_ms)} must be 1.."
            f"{num(cfg.watchdog_ms / 2)} (half of watchdog_ms) so the module's watchdog stays "
            "fed on an idle belt"
        )


def _check_serial_path(key: str, path: str) -> None:
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise IoConfigError(f"{key}: {path} does not exist (serial device for RTU)") from None
    except OSError as exc:
        raise IoConfigError(f"{key}: {path}: {exc.strerror}") from None
    if not stat.S_ISCHR(mode):
        raise IoConfigError(f"{key}: {path} is not a character device (serial device for RTU)")


def load_io_config(
    path: str | os.PathLike[str],
    *,
    check_paths: bool = False,
    section: str = "io",
) -> IoConfig:
    """Read the `[io]` table of a TOML file; file and syntax errors are IoConfigError too."""
    p = Path(path)
    try:
        doc = load_toml(p)
    except TableError as exc:
        raise IoConfigError(str(exc)) from None
    table = doc.get(section, {})
    if not isinstance(table, dict):
        raise IoConfigError(f"{p}: {section}: {_describe(table)} is not a table")
    return parse_io_config(table, section, check_paths=check_paths)


def _has_cap_sys_nice() -> bool:
    """CAP_SYS_NICE (bit 23) in this process' effective set: SCHED_FIFO at any priority."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("CapEff:"):
                    return bool(int(line.split()[1], 16) >> 23 & 1)
    except OSError:
        pass
    return False


def resource_infinity() -> int:
    import resource

    return int(resource.RLIM_INFINITY)


def check_realtime_grantable(
    cfg: IoConfig,
    where: str = "io",
    *,
    limit: int | None = None,
    privileged: bool | None = None,
) -> None:
    """Refuse a realtime_priority this process could never get: above its RLIMIT_RTPRIO (under
    systemd, the unit's LimitRTPRIO=) without CAP_SYS_NICE. The writer would otherwise warn and
    run at the normal scheduler, with pulse edges late by whatever the CPU is doing."""
    prio = cfg.realtime_priority
    if prio == 0:
        return
    if limit is None:
        import resource

        limit = resource.getrlimit(resource.RLIMIT_RTPRIO)[1]  # the soft one may be raised to it
    if privileged is None:
        privileged = _has_cap_sys_nice()
    if privileged or limit == resource_infinity() or prio <= limit:
        return
    raise IoConfigError(
        f"{where}.realtime_priority: {prio} is above the realtime priority this service may use "
        f"({limit}: the unit's LimitRTPRIO=); lower it or raise LimitRTPRIO"
    )
