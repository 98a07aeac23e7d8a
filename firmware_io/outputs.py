"""The jet outputs as the rest of vegbot sees them, and the factory that builds them.

`Outputs` is the whole interface: pulse, set, all off, health, close. Every backend is the same
queued writer thread over a different bus (Modbus TCP, Modbus RTU, dry run, or a simulated
module), so timing and safety behave the same in a dry run as on the belt.
"""

from __future__ import annotations

import abc
import atexit
import logging
import math
import time
import weakref
from collections.abc import Callable
from dataclasses import replace
from types import TracebackType
from typing import TYPE_CHECKING, Any

from .bus import Bus
from .config import IoConfig
from .writer import Kind, Writer

if TYPE_CHECKING:
    from .simdevice import SimIoDevice

log = logging.getLogger("vegbot.io")


class Outputs(abc.ABC):
    """Jet lanes 0..lane_count-1, each one coil. Thread-safe; nothing here blocks on the bus."""

    @property
    @abc.abstractmethod
    def lane_count(self) -> int: ...

    @abc.abstractmethod
    def pulse(self, lane: int, ms: float | None = None, at: float | None = None) -> None:
        """Turn `lane` on at `at` (time.monotonic() the module should see the on-edge; None =
        now) for `ms` (None = the configured pulse_ms); the off-edge is queued with it."""

    @abc.abstractmethod
    def set(self, lane: int, on: bool) -> None:
        """Turn a lane on (until set off, or its max_on_ms cap) or off, now."""

    @abc.abstractmethod
    def all_off(self) -> None:
        """Cancel everything queued and write every lane off, first thing."""

    @abc.abstractmethod
    def health(self) -> dict[str, Any]:
        """Link and write counters; see docs/io.md for the keys."""

    @abc.abstractmethod
    def wait_ready(self, timeout: float) -> bool:
        """Wait for the start-up connect and all-off; True if the module confirmed it."""

    @abc.abstractmethod
    def wait_idle(self, timeout: float) -> bool:
        """Wait until every queued edge has been written (or failed)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Write every lane off, then stop the writer and release the bus."""

    def __enter__(self) -> Outputs:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


class _Scheduled(Outputs):
    """Argument checks shared by both hosts of the writer; subclasses deliver the edges."""

    config: IoConfig
    device: SimIoDevice | None
    _now: Callable[[], float] = staticmethod(time.monotonic)  # the writer's clock

    @property
    def lane_count(self) -> int:
        return len(self.config.lanes)

    @abc.abstractmethod
    def _submit(self, kind: Kind, t: float, lane: int, until: float = math.inf) -> bool: ...

    def _lane(self, lane: int) -> int:
        if isinstance(lane, bool) or not isinstance(lane, int) or not 0 <= lane < self.lane_count:
            raise ValueError(f"lane {lane!r} does not exist (lanes 0..{self.lane_count - 1})")
        return lane

    def pulse(self, lane: int, ms: float | None = None, at: float | None = None) -> None:
        lane = self._lane(lane)
        width = self.config.pulse_ms if ms is None else float(ms)
        if not (width > 0 and math.isfinite(width)):
            raise ValueError(f"pulse width {ms!r} ms is not a positive number")
        t = self._now() if at is None else float(at)
        if not math.isfinite(t):
            raise ValueError(f"pulse time {at!r} is not a finite time.monotonic() value")
        if not self._submit(Kind.ON, t, lane, t + width / 1000):
            log.warning("pulse on lane %d not delivered (closed, or I/O process down)", lane)

    def set(self, lane: int, on: bool) -> None:
        lane = self._lane(lane)
        if not self._submit(Kind.ON if on else Kind.SET_OFF, self._now(), lane):
            log.warning("set lane %d not delivered (closed, or I/O process down)", lane)

    def _register_atexit(self) -> None:
        # An interpreter exit without close() must still leave the coils off.
        self._atexit = _closer(weakref.ref(self))
        atexit.register(self._atexit)

    def _unregister_atexit(self) -> None:
        atexit.unregister(self._atexit)


class ThreadOutputs(_Scheduled):
    """The writer thread inside this process (writer = "thread")."""

    def __init__(self, bus: Bus, cfg: IoConfig, device: SimIoDevice | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.config = cfg
        self.bus = bus
        self.device = device  # the simulated module behind backend "sim", else None
        self._now = clock
        self._writer = Writer(bus, cfg, clock)
        self._closed = False
        self._writer.start()
        self._register_atexit()

    def _submit(self, kind: Kind, t: float, lane: int, until: float = math.inf) -> bool:
        return self._writer.submit(kind, t, lane, until)

    def all_off(self) -> None:
        self._writer.all_off()

    def health(self) -> dict[str, Any]:
        return self._writer.health()

    def wait_ready(self, timeout: float) -> bool:
        return self._writer.wait_ready(timeout)

    def wait_idle(self, timeout: float) -> bool:
        return self._writer.wait_idle(timeout)

    @property
    def writer(self) -> Writer:
        """The writer itself: a test with a manual clock wakes it and waits for it to settle."""
        return self._writer

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._unregister_atexit()
        # Worst case: one write in flight, one connect and one all-off, each a bus timeout.
        if not self._writer.stop(timeout=4 * self.config.timeout_s + 2.0):
            log.error("I/O writer did not stop in time; coils may be left to the watchdog")
        if self.device is not None:
            self.device.close()


class ProcessOutputs(_Scheduled):
    """The writer thread in its own I/O process (writer = "process", the default)."""

    def __init__(self, cfg: IoConfig, device: SimIoDevice | None = None,
                 child_cfg: IoConfig | None = None) -> None:
        from .ioproc import IoProcess

        self.config = cfg
        self.device = device
        self._closed = False
        self._proc = IoProcess(child_cfg or cfg)
        self._register_atexit()

    def _submit(self, kind: Kind, t: float, lane: int, until: float = math.inf) -> bool:
        if kind is Kind.ON and until != math.inf:
            return self._proc.send({"op": "pulse", "lane": lane, "t": t, "until": until})
        return self._proc.send({"op": "set", "lane": lane, "t": t, "on": kind is Kind.ON})

    def all_off(self) -> None:
        if not self._proc.send({"op": "all_off"}):
            log.warning("all off not delivered (closed, or I/O process down)")

    def health(self) -> dict[str, Any]:
        return self._proc.health()

    def _poll(self, key: str, timeout: float) -> dict[str, Any] | None:
        deadline = time.monotonic() + timeout
        while True:
            h = self._proc.health()
            if h.get(key):
                return h
            if time.monotonic() >= deadline or self._closed:
                return None
            time.sleep(0.005)

    def wait_ready(self, timeout: float) -> bool:
        h = self._poll("ready", timeout)
        return bool(h and h["connected"])

    def wait_idle(self, timeout: float) -> bool:
        return self._poll("idle", timeout) is not None

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._unregister_atexit()
        self._proc.close(timeout=4 * self.config.timeout_s + 3.0)
        if self.device is not None:
            self.device.close()


def _closer(ref: weakref.ref[_Scheduled]) -> Any:
    def close() -> None:
        outputs = ref()
        if outputs is not None:
            outputs.close()

    return close


def open_outputs(cfg: IoConfig) -> Outputs:
    """Start the outputs for a config. Returns at once; the writer connects and writes all
    coils off in the background (wait_ready() to wait for it). A module that is down is an
    outage, retried for as long as it lasts, not an error here."""
    device = None
    child_cfg = cfg
    if cfg.backend == "sim":
        from .simdevice import SimIoDevice

        device = SimIoDevice(tcp=(cfg.host, cfg.port), unit_id=cfg.unit_id,
                             coils=max(cfg.lanes) + 1).start()
        host, port = device.tcp_address
        child_cfg = replace(cfg, host=host, port=port)
    if cfg.writer == "process":
        return ProcessOutputs(cfg, device, child_cfg)
    if cfg.backend == "dry-run":
        from .dryrun import DryRunBus

        return ThreadOutputs(DryRunBus(), cfg)
    from .modbus_bus import open_bus

    return ThreadOutputs(open_bus(child_cfg), cfg, device=device)
