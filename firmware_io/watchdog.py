"""The I/O module's own communication watchdog: armed and checked by the writer at every
(re)connect, before any coil is written.

The host's off-write is timed to the millisecond, but it needs the host alive. If the I/O
process dies mid-pulse (SIGKILL, OOM, power), only the module can turn the coil off: its
watchdog drops every output when no request has fed it for `watchdog_ms`. With keepalive_ms at
most half of that, a healthy idle link always feeds it; a coil then stays on at most pulse_ms +
watchdog_ms after its host died (config.py checks that this is within max_on_ms).

"wago": WAGO 750 Modbus TCP couplers' registers (docs/io.md, "Setting the module watchdog"):
0x1000 time in 100 ms units, 0x1001 function-code mask, 0x1006 status (0 stopped, 1 running,
2 expired), 0x1007 restart. From the vendor's documentation as we know it: check it against
your coupler's manual. The simulated module (simdevice.py) implements the same registers, so
the tests exercise this code against a watchdog that really drops the outputs.

Moxa ioLogik and Advantech ADAM modules configure theirs in their web console or utility, not
over Modbus: watchdog = "none" there, with keepalive_ms below the period set on the module."""

from __future__ import annotations

from .bus import Bus, BusError
from .config import IoConfig

WAGO_TIME = 0x1000
WAGO_MASK = 0x1001
WAGO_STATUS = 0x1006
WAGO_RESTART = 0x1007
# Bit n-1 for function n: read coils (1), write coil (5) and write coils (15) feed it, which is
# all the writer sends once armed.
WAGO_FEEDERS = (1 << 0) | (1 << 4) | (1 << 14)
STOPPED, RUNNING, EXPIRED = 0, 1, 2


class WatchdogError(BusError):
    """The module's watchdog could not be armed, or does not read back as armed."""


def arm(bus: Bus, cfg: IoConfig) -> str:
    """Arm the module's watchdog for cfg.watchdog_ms; returns what it reads back, in words.
    Raises WatchdogError (or the bus's own errors for a link that fails meanwhile)."""
    units = round(cfg.watchdog_ms / 100)
    want = [units, WAGO_FEEDERS]
    if bus.read_registers(WAGO_TIME, 2) != want:
        bus.write_registers(WAGO_TIME, want)
    status = bus.read_registers(WAGO_STATUS, 1)[0]
    if status != RUNNING:
        # Expired (it dropped the outputs once already) or stopped: start it again.
        bus.write_registers(WAGO_RESTART, [1])
        status = bus.read_registers(WAGO_STATUS, 1)[0]
    got = bus.read_registers(WAGO_TIME, 2)
    if got != want or status != RUNNING:
        raise WatchdogError(
            f"{bus.name}: module watchdog reads back time {got[0]} x 100 ms, mask {got[1]:#06x}, "
            f"status {status}; wanted {units} x 100 ms, mask {WAGO_FEEDERS:#06x}, running (1)"
        )
    return f"{units * 100} ms, status running"
