"""A bus with no module behind it: every write is logged and kept, none can fail.

It sits under the same writer thread as the real buses, so a dry run schedules, caps and
forces off exactly as production does, and tests can read what would have been written.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence

from .bus import DeviceException

log = logging.getLogger("vegbot.io.dryrun")


class DryRunBus:
    name = "dry-run"

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock  # the writer's, so the log's times are on the same clock
        self._lock = threading.Lock()
        self._coils: dict[int, bool] = {}
        self._writes: list[tuple[float, int, bool]] = []

    def connect(self) -> None:
        pass

    def close(self) -> None:
        pass

    def write_coil(self, address: int, value: bool) -> None:
        t = self._clock()
        with self._lock:
            self._coils[address] = value
            self._writes.append((t, address, value))
        log.info("dry-run: coil %d %s", address, "on" if value else "off",
                 extra={"COIL": address, "VALUE": int(value), "T_MONO": t})

    def write_coils(self, address: int, values: Sequence[bool]) -> None:
        for i, v in enumerate(values):
            self.write_coil(address + i, v)

    def read_coils(self, address: int, count: int) -> list[bool]:
        with self._lock:
            return [self._coils.get(address + i, False) for i in range(count)]

    def read_registers(self, address: int, count: int) -> list[int]:
        raise DeviceException(1, 3, address)  # no module: no registers (no watchdog)

    def write_registers(self, address: int, values: Sequence[int]) -> None:
        raise DeviceException(1, 16, address)

    def writes(self) -> list[tuple[float, int, bool]]:
        """Every write so far as (time.monotonic(), coil, value)."""
        with self._lock:
            return list(self._writes)
