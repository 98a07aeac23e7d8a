"""What the writer thread needs from a coil bus, and the two ways a write can fail.

The writer treats the two failures differently, so they are separate types: a LinkError means
nothing is known about the module (reconnect, then write everything off); a DeviceException
means the module is there and said no (count it, keep the link).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

# Modbus exception codes (Modbus Application Protocol v1.1b3, section 7).
EXCEPTION_NAMES = {
    1: "illegal function",
    2: "illegal data address",
    3: "illegal data value",
    4: "server device failure",
    5: "acknowledge",
    6: "server device busy",
    8: "memory parity error",
    10: "gateway path unavailable",
    11: "gateway target device failed to respond",
}


class BusError(Exception):
    """A coil write or read did not succeed."""


class LinkError(BusError):
    """No usable answer: cannot connect, connection lost, no reply in time, garbled reply."""


class DeviceException(BusError):
    """The module answered with a Modbus exception response."""

    def __init__(self, code: int, function: int, address: int) -> None:
        self.code = code
        self.function = function
        self.address = address
        name = EXCEPTION_NAMES.get(code, "unknown exception")
        super().__init__(f"device answered exception {code} ({name}) to function {function} "
                         f"at coil {address}")


class Bus(Protocol):
    """A connection to one module's coils. Used from one thread only (the writer)."""

    name: str

    def connect(self) -> None:
        """Open the link if it is not open; raise LinkError."""

    def write_coil(self, address: int, value: bool) -> None:
        """Write one coil and wait for the confirmation; raise LinkError or DeviceException."""

    def write_coils(self, address: int, values: Sequence[bool]) -> None:
        """Write consecutive coils in one request."""

    def read_coils(self, address: int, count: int) -> list[bool]:
        """Read consecutive coils."""

    def read_registers(self, address: int, count: int) -> list[int]:
        """Read consecutive holding registers (the module watchdog's settings)."""

    def write_registers(self, address: int, values: Sequence[int]) -> None:
        """Write consecutive holding registers in one request."""

    def close(self) -> None:
        """Drop the link; the next connect() opens a fresh one."""
