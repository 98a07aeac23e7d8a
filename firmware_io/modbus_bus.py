"""Coil bus over pymodbus: Modbus TCP, and Modbus RTU over a serial port (pyserial).

Written against pymodbus 3.16 (pinned): the unit id keyword is `device_id=`. pymodbus is
imported only inside firmware_io.

Retries are off and the timeout is the config's: pymodbus' defaults (3 s, 3 retries) would hold
the writer thread, and with it every other lane's off-write, for 12 s on a dead module.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
from collections.abc import Sequence
from typing import Any

import serial
from pymodbus.client import ModbusSerialClient, ModbusTcpClient
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException

from .bus import DeviceException, LinkError
from .config import IoConfig

_FC_WRITE_COIL = 5
_FC_WRITE_COILS = 15
_FC_READ_COILS = 1


def quiet_pymodbus() -> None:
    """Keep pymodbus' own per-attempt error lines out of the log.

    It logs every failed connect and every timeout at ERROR; vegbot reports an outage once
    (vegbot.io.link). Left alone if someone set a level on purpose, to debug the protocol.
    """
    lg = logging.getLogger("pymodbus")
    if lg.level == logging.NOTSET:
        lg.setLevel(logging.CRITICAL)


class _ModbusBus:
    """Shared request/answer handling; subclasses open the link."""

    name: str
    _client: Any

    def __init__(self, unit_id: int, timeout_s: float) -> None:
        quiet_pymodbus()
        self._unit = unit_id
        self._timeout_s = timeout_s

    def connect(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        # Closing a broken link must not raise: it is what we do after a failure.
        with contextlib.suppress(Exception):
            self._client.close()

    def _call(self, what: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
        if not self._client.connected:
            raise LinkError(f"{self.name}: not connected")
        try:
            rr = fn(*args, device_id=self._unit, **kwargs)
        except ModbusIOException:
            # pymodbus raises this for "no response" (and dev id mismatch); either way the
            # link's state is unknown, so drop it: a late answer must not be taken for the next.
            self.close()
            raise LinkError(
                f"{self.name}: no reply to {what} within {self._timeout_s * 1000:g} ms"
            ) from None
        except ConnectionException:
            self.close()
            raise LinkError(f"{self.name}: connection closed during {what}") from None
        except (OSError, serial.SerialException) as exc:
            self.close()
            raise LinkError(f"{self.name}: connection lost during {what}: {_short(exc)}") from None
        except ModbusException as exc:
            self.close()
            raise LinkError(f"{self.name}: {what} failed: {_short(exc)}") from None
        if rr is None:
            raise LinkError(f"{self.name}: empty reply to {what}")
        if rr.isError():
            fc = getattr(rr, "function_code", 0) & 0x7F
            raise DeviceException(int(getattr(rr, "exception_code", 0)), fc,
                                  int(args[0]) if args else -1)
        return rr

    def write_coil(self, address: int, value: bool) -> None:
        rr = self._call(f"write coil {address}", self._client.write_coil, address, value)
        # The answer echoes address and value; on RTU (no transaction ids) a mismatch means we
        # read somebody else's or a stale frame.
        if rr.address != address or bool(rr.bits[0]) != bool(value):
            self.close()
            raise LinkError(f"{self.name}: reply to write coil {address} does not match")

    def write_coils(self, address: int, values: Sequence[bool]) -> None:
        rr = self._call(f"write coils {address}+{len(values)}", self._client.write_coils,
                        address, list(values))
        if rr.address != address:
            self.close()
            raise LinkError(f"{self.name}: reply to write coils {address} does not match")

    def read_coils(self, address: int, count: int) -> list[bool]:
        rr = self._call(f"read coils {address}+{count}", self._client.read_coils, address,
                        count=count)
        bits = list(rr.bits)
        if len(bits) < count:
            self.close()
            raise LinkError(f"{self.name}: short reply to read coils {address}+{count}")
        return [bool(b) for b in bits[:count]]


    def read_registers(self, address: int, count: int) -> list[int]:
        rr = self._call(f"read registers {address:#06x}+{count}",
                        self._client.read_holding_registers, address, count=count)
        regs = list(rr.registers)
        if len(regs) < count:
            self.close()
            raise LinkError(f"{self.name}: short reply to read registers {address:#06x}")
        return [int(v) for v in regs[:count]]

    def write_registers(self, address: int, values: Sequence[int]) -> None:
        rr = self._call(f"write registers {address:#06x}+{len(values)}",
                        self._client.write_registers, address, list(values))
        if rr.address != address:
            self.close()
            raise LinkError(f"{self.name}: reply to write registers {address:#06x} does not match")


class ModbusTcpBus(_ModbusBus):
    def __init__(self, host: str, port: int, unit_id: int, timeout_s: float) -> None:
        super().__init__(unit_id, timeout_s)
        self.name = f"tcp {host}:{port}"
        self._addr = (host, port)
        self._client = ModbusTcpClient(host, port=port, timeout=timeout_s, retries=0)

    def connect(self) -> None:
        if self._client.connected:
            return
        # Opened here rather than by client.connect(), which logs the reason and returns only
        # False; the reason belongs in vegbot's outage line and health().
        try:
            sock = socket.create_connection(self._addr, timeout=self._timeout_s)
        except OSError as exc:
            raise LinkError(f"{self.name}: connect failed: {_short(exc)}") from None
        # One small request per write: never let Nagle hold one back.
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._client.socket = sock


class ModbusRtuBus(_ModbusBus):
    def __init__(self, device: str, baudrate: int, parity: str, stopbits: int, unit_id: int,
                 timeout_s: float) -> None:
        super().__init__(unit_id, timeout_s)
        self.name = f"rtu {device}"
        self._device = device
        self._client = ModbusSerialClient(device, baudrate=baudrate, parity=parity,
                                          stopbits=stopbits, timeout=timeout_s, retries=0)

    def connect(self) -> None:
        if self._client.connected:
            return
        if not os.path.exists(self._device):
            raise LinkError(f"{self.name}: serial device does not exist")
        # Opened as client.connect() would (exclusive lock included), but keeping the reason.
        p = self._client.comm_params
        try:
            port = serial.serial_for_url(
                self._device, timeout=self._timeout_s, write_timeout=self._timeout_s,
                bytesize=8, stopbits=p.stopbits, baudrate=p.baudrate, parity=p.parity,
                exclusive=True,
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError(f"{self.name}: cannot open serial device: {_short(exc)}") from None
        port.inter_byte_timeout = self._client.inter_byte_timeout
        self._client.socket = port


def open_bus(cfg: IoConfig, host: str | None = None, port: int | None = None) -> _ModbusBus:
    """The bus for a tcp/rtu/sim config (sim passes the simulator's address)."""
    if cfg.backend == "rtu":
        assert cfg.device is not None  # parse_io_config requires it for rtu
        return ModbusRtuBus(cfg.device, cfg.baudrate, cfg.parity, cfg.stopbits, cfg.unit_id,
                            cfg.timeout_s)
    return ModbusTcpBus(host or cfg.host, port if port is not None else cfg.port, cfg.unit_id,
                        cfg.timeout_s)


def _short(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    text = str(exc).replace("Modbus Error: ", "")
    return text.splitlines()[0] if text else type(exc).__name__
