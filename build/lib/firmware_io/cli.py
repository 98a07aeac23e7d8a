"""`vegbot io status` and `vegbot io pulse`: commissioning the jets from a shell.

Exit codes follow sysexits.h: 78 bad config, 69 module unreachable, 76 module answered with
a Modbus exception, 64 bad arguments. Errors are one line on stderr, `vegbot: ...`.
Stop the daemon first: two masters writing the same coils fight.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import statistics
import sys
import time
from collections.abc import Iterator, Sequence
from typing import Any

from .bus import BusError, DeviceException, LinkError
from .config import IoConfig, IoConfigError, load_io_config

EX_OK = 0
EX_USAGE = 64
EX_UNAVAILABLE = 69
EX_PROTOCOL = 76
EX_CONFIG = 78


def add_subcommand(subparsers: Any) -> None:
    """Add `io` (with `status` and `pulse`) to an argparse subparsers object."""
    io = subparsers.add_parser("io", help="field I/O: check the module, pulse a jet",
                               description="Commission the jet outputs.")
    sub = io.add_subparsers(dest="io_command", metavar="{status,pulse}", required=True)
    st = sub.add_parser("status", help="reachability, round trip and coil state of each lane")
    st.add_argument("--config", required=True, metavar="FILE", help="vegbot TOML config")
    st.set_defaults(func=cmd_status)
    pu = sub.add_parser("pulse", help="pulse one lane's jet")
    pu.add_argument("--config", required=True, metavar="FILE", help="vegbot TOML config")
    pu.add_argument("--lane", type=int, required=True, metavar="N", help="lane index, from 0")
    pu.add_argument("--ms", type=float, default=None, metavar="D",
                    help="pulse width in ms (default: io.pulse_ms)")
    pu.set_defaults(func=cmd_pulse)


def _fail(message: str, code: int) -> int:
    print(f"vegbot: {message}", file=sys.stderr)
    return code


def _load(path: str) -> IoConfig:
    return load_io_config(path, check_paths=True)


@contextlib.contextmanager
def _own_reporting() -> Iterator[None]:
    """The command reports the outcome itself, in one line: keep the writer's warnings about
    the same event (outage, refusal) from doubling it. Errors still get through."""
    lg = logging.getLogger("vegbot.io")
    old = lg.level
    lg.setLevel(max(old, logging.ERROR))
    try:
        yield
    finally:
        lg.setLevel(old)


def cmd_status(args: argparse.Namespace) -> int:
    try:
        cfg = _load(args.config)
    except IoConfigError as exc:
        return _fail(str(exc), EX_CONFIG)
    with _own_reporting():
        return _status(cfg)


def _status(cfg: IoConfig) -> int:
    if cfg.backend == "dry-run":
        print("dry-run: no module; writes are only logged")
        _print_lanes(cfg, None)
        return EX_OK
    from .modbus_bus import open_bus

    device = None
    host, port = cfg.host, cfg.port
    if cfg.backend == "sim":
        from .simdevice import SimIoDevice

        device = SimIoDevice(tcp=(cfg.host, cfg.port), unit_id=cfg.unit_id,
                             coils=max(cfg.lanes) + 1).start()
        host, port = device.tcp_address
    bus = open_bus(cfg, host, port)
    try:
        bus.connect()
        states: list[bool | None] = []
        rtts: list[float] = []
        for _ in range(5):
            t0 = time.perf_counter()
            states = [bus.read_coils(c, 1)[0] for c in cfg.lanes]
            rtts.append((time.perf_counter() - t0) / len(cfg.lanes))
    except DeviceException as exc:
        return _fail(f"{cfg.target()}: {exc}", EX_PROTOCOL)
    except LinkError as exc:
        return _fail(f"{cfg.target()} unreachable: {_reason(exc)}", EX_UNAVAILABLE)
    finally:
        bus.close()
        if device is not None:
            device.close()
    print(f"{cfg.target()}: reachable; read round trip {statistics.median(rtts) * 1000:.2f} ms "
          f"(median of {len(rtts)}, max {max(rtts) * 1000:.2f} ms)")
    _print_lanes(cfg, states)
    return EX_OK


def _print_lanes(cfg: IoConfig, states: Sequence[bool | None] | None) -> None:
    for i, coil in enumerate(cfg.lanes):
        state = "?" if states is None else ("ON" if states[i] else "off")
        print(f"  {cfg.lane_name(i):<12} coil {coil:5d}  {state}")


def _reason(exc: BusError) -> str:
    return str(exc).split(": ", 1)[-1]


def cmd_pulse(args: argparse.Namespace) -> int:
    try:
        cfg = _load(args.config)
    except IoConfigError as exc:
        return _fail(str(exc), EX_CONFIG)
    if not 0 <= args.lane < len(cfg.lanes):
        return _fail(f"--lane {args.lane}: no such lane; the config has lanes "
                     f"0..{len(cfg.lanes) - 1}", EX_USAGE)
    ms = cfg.pulse_ms if args.ms is None else args.ms
    if not 0 < ms <= cfg.max_on_ms:
        return _fail(f"--ms {ms:g}: out of range; allowed (0, {cfg.max_on_ms:g}] "
                     "(io.max_on_ms)", EX_USAGE)
    with _own_reporting():
        return _pulse(cfg, args.lane, ms)


def _pulse(cfg: IoConfig, lane: int, ms: float) -> int:
    from .outputs import open_outputs

    outputs = open_outputs(cfg)
    try:
        if not outputs.wait_ready(2 * cfg.timeout_s + 2):
            return _health_failure(cfg, outputs.health(), "unreachable")
        t = time.monotonic() + 0.005
        outputs.pulse(lane, ms, at=t)
        outputs.wait_idle(ms / 1000 + 4 * cfg.timeout_s + 1)
        h = outputs.health()
        if h["failed_writes"] or h["late_skipped"] or h["duty_limited"]:
            return _health_failure(cfg, h, f"pulse on lane {lane} failed")
        seen = ""
        device = getattr(outputs, "device", None)
        if device is not None:
            coil = cfg.lanes[lane]
            times = [e[0] for e in device.edges() if e[1] == coil]
            if len(times) >= 2:
                seen = f"; module saw it {(times[1] - times[0]) * 1000:.1f} ms wide"
        print(f"{cfg.lane_name(lane)} (coil {cfg.lanes[lane]}) pulsed {ms:g} ms on "
              f"{cfg.target()}; write round trip {h['round_trip_ms'] or 0:.2f} ms{seen}")
        return EX_OK
    finally:
        outputs.close()


def _health_failure(cfg: IoConfig, h: dict[str, Any], what: str) -> int:
    if h["exception_replies"]:
        return _fail(f"{cfg.target()}: {h['last_error']}", EX_PROTOCOL)
    reason = h["last_error"] or "no answer"
    return _fail(f"{cfg.target()} {what}: {reason.split(': ', 1)[-1]}", EX_UNAVAILABLE)


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry for checkouts without the daemon: python -m firmware_io.cli io ..."""
    ap = argparse.ArgumentParser(prog="vegbot")
    add_subcommand(ap.add_subparsers(dest="command", required=True))
    args = ap.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
