"""A simulated I/O module: a real pymodbus server, on TCP and/or RTU serial ports.

It keeps a log of every coil edge with its time.monotonic() time (the clock is system-wide on
Linux, so another process's times compare directly): tests and the belt simulator read from it
what the jets really did. Fault controls make it go silent, answer with exceptions, drop its
TCP connections, or die and come back.

It has a WAGO-style communication watchdog (holding registers 0x1000 time in 100 ms units,
0x1001 function-code mask, 0x1006 status, 0x1007 restart; firmware_io/watchdog.py): once armed,
a request of a masked function feeds it, and when none came for the time it drops every output
and answers coil writes with exception 4 until it is restarted.

All listeners share one coil table, like a module with an Ethernet and a serial port.

    python -m firmware_io.simdevice --tcp 127.0.0.1:1502 [--rtu /dev/pts/7 --baudrate 115200]
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, cast

from pymodbus import FramerType
from pymodbus.constants import ExcCodes
from pymodbus.pdu import ModbusPDU
from pymodbus.server import ModbusSerialServer, ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from . import watchdog as wd
from .modbus_bus import quiet_pymodbus

log = logging.getLogger("vegbot.io.sim")

Edge = tuple[float, int, bool]
_WRITE_FCS = (5, 15)


class SimIoDevice:
    def __init__(
        self,
        *,
        tcp: tuple[str, int] | None = ("127.0.0.1", 0),
        serial: Sequence[str] = (),
        baudrate: int = 115200,
        parity: str = "N",
        stopbits: int = 1,
        unit_id: int = 1,
        coils: int = 4096,
        on_edge: Callable[[float, int, bool], None] | None = None,
    ) -> None:
        quiet_pymodbus()
        if not 1 <= coils <= 65536:
            raise ValueError(f"coils={coils} is not 1..65536")
        self._tcp_want = tcp
        self._serial = tuple(serial)
        self._serial_args: dict[str, Any] = {
            "baudrate": baudrate, "parity": parity, "stopbits": stopbits}
        self._unit = unit_id
        self._ncoils = coils
        self._on_edge = on_edge
        self._lock = threading.Lock()
        self._state = bytearray(coils)
        self._edges: list[Edge] = []
        self._requests = 0
        self._silent = False
        self._exception: ExcCodes | None = None
        self._servers: list[Any] = []
        self._context: Any = None
        self._tcp_bound: tuple[str, int] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._wd_time = 0  # 100 ms units; 0: off
        self._wd_mask = 0
        self._wd_status = wd.STOPPED
        self._wd_fed = 0.0
        self._wd_expiries = 0
        self._coil_regs: list[int] | None = None  # the coil table's registers, to drop them
        self._wd_task: asyncio.Task[None] | None = None

    # ---- life cycle --------------------------------------------------------------------

    def start(self) -> SimIoDevice:
        """Start the server thread and listen; raise OSError if an address is unusable."""
        loop = asyncio.new_event_loop()
        self._loop = loop
        self._thread = threading.Thread(target=loop.run_forever, name="vegbot-simdevice",
                                        daemon=True)
        self._thread.start()
        try:
            self._call(self._listen(fresh=True))
        except BaseException:
            self.close()
            raise
        return self

    def stop(self, *, hold_outputs: bool = False) -> None:
        """Die: stop listening and cut every connection. By default its outputs drop, as a
        module's do when it loses power (off-edges are logged now); hold_outputs keeps them,
        like a coupler that holds its last state while its fieldbus side reboots."""
        self._call(self._close_servers())
        if not hold_outputs:
            self._power_off()

    def restart(self) -> None:
        """Come back on the same addresses (the same TCP port)."""
        self._call(self._listen(fresh=False))

    def close(self) -> None:
        """Stop for good and end the server thread."""
        loop, thread = self._loop, self._thread
        if loop is None or thread is None:
            return
        if thread.is_alive():
            try:
                self._call(self._close_servers())
                self._call(_cancel_others())
            finally:
                loop.call_soon_threadsafe(loop.stop)
                thread.join(5)
        loop.close()
        self._loop = self._thread = None

    def __enter__(self) -> SimIoDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- what the tests read -----------------------------------------------------------

    @property
    def tcp_address(self) -> tuple[str, int]:
        if self._tcp_bound is None:
            raise RuntimeError("the simulated device has no TCP listener")
        return self._tcp_bound

    def edges(self) -> list[Edge]:
        """Every coil change so far, as (time.monotonic(), coil, value), oldest first."""
        with self._lock:
            return list(self._edges)

    def coils(self, address: int = 0, count: int = 1) -> list[bool]:
        with self._lock:
            return [bool(v) for v in self._state[address:address + count]]

    def watchdog(self) -> dict[str, int]:
        """The watchdog's registers as set, and how often it expired."""
        with self._lock:
            return {"time_ms": 100 * self._wd_time, "mask": self._wd_mask,
                    "status": self._wd_status, "expiries": self._wd_expiries}

    @property
    def requests(self) -> int:
        """Requests received (including ignored and refused ones)."""
        with self._lock:
            return self._requests

    # ---- faults ------------------------------------------------------------------------

    def go_silent(self, silent: bool = True) -> None:
        """Ignore every request: no answer, nothing written (a hung module, a cut cable)."""
        with self._lock:
            self._silent = silent

    def answer_exceptions(self, code: int | None = 4) -> None:
        """Answer every request with this Modbus exception code (None: answer normally)."""
        with self._lock:
            self._exception = None if code is None else ExcCodes(code)

    def drop_connections(self) -> None:
        """Close every open TCP connection; keep listening and keep the outputs."""
        self._call(self._drop())

    # ---- inside the server thread ------------------------------------------------------

    def _call(self, coro: Any) -> Any:
        assert self._loop is not None
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(10)

    def _device(self) -> SimDevice:
        # Four separate tables, coils addressed bit by bit: protocol address 0 is coil 0,
        # as `mbpoll -0` counts. SimData(count=N) would be squared inside pymodbus; a value
        # list is not.
        def bits(n: int) -> list[SimData]:
            return [SimData(0, values=[False] * n, datatype=DataType.BITS)]

        def regs() -> list[SimData]:
            return [SimData(0, values=[0] * 16, datatype=DataType.REGISTERS)]

        holding = [*regs(), SimData(wd.WAGO_TIME, values=[0] * 16, datatype=DataType.REGISTERS)]
        return SimDevice(id=self._unit, simdata=(bits(self._ncoils), bits(16), holding, regs()),
                         action=self._action)

    async def _listen(self, fresh: bool) -> None:
        if self._servers:
            return
        # A restart after stop(hold_outputs=True) keeps the old table; pymodbus only builds
        # a table from a SimDevice, so it builds one and the old one replaces it below.
        context = None if fresh else self._context
        device = self._device()
        servers: list[Any] = []
        try:
            srv: Any
            if self._tcp_want is not None:
                addr = self._tcp_bound or self._tcp_want
                srv = ModbusTcpServer(device, address=addr, trace_pdu=self._trace)
                await self._serve(srv, f"tcp {addr[0]}:{addr[1]}")
                servers.append(srv)
                self._tcp_bound = srv.transport.sockets[0].getsockname()[:2]
            for path in self._serial:
                srv = ModbusSerialServer(device, framer=FramerType.RTU, port=path,
                                         trace_pdu=self._trace, **self._serial_args)
                await self._serve(srv, f"rtu {path}")
                servers.append(srv)
        except BaseException:
            for srv in servers:
                await srv.shutdown()
            raise
        # One coil table for all listeners (pymodbus gives each server its own otherwise).
        self._context = context if context is not None else servers[0].context
        for srv in servers:
            srv.context = self._context
        self._servers = servers
        if self._wd_task is None or self._wd_task.done():
            self._wd_task = asyncio.get_running_loop().create_task(self._watch())
        log.info("simulated I/O module listening: %s", self.describe())

    async def _watch(self) -> None:
        """The module's watchdog timer, checked every 2 ms."""
        while True:
            await asyncio.sleep(0.002)
            self._expire_if_starved(time.monotonic())

    def _expire_if_starved(self, now: float) -> None:
        changed: list[Edge] = []
        with self._lock:
            if self._wd_status != wd.RUNNING or not self._wd_time:
                return
            if now - self._wd_fed <= self._wd_time * 0.1:
                return
            self._wd_status = wd.EXPIRED
            self._wd_expiries += 1
            for coil, v in enumerate(self._state):
                if v:
                    changed.append((now, coil, False))
            self._edges.extend(changed)
            self._state = bytearray(self._ncoils)
            if self._coil_regs is not None:
                self._coil_regs[:] = [0] * len(self._coil_regs)
        log.warning("simulated I/O module: watchdog expired after %d ms unfed; outputs off",
                    100 * self._wd_time)
        if self._on_edge is not None:
            for edge in changed:
                self._on_edge(*edge)

    async def _serve(self, srv: Any, where: str) -> None:
        try:
            await srv.serve_forever(background=True)
        except RuntimeError:
            raise OSError(f"simulated I/O module cannot listen on {where}") from None

    def describe(self) -> str:
        parts = []
        if self._tcp_want is not None:
            host, port = self._tcp_bound or self._tcp_want
            parts.append(f"tcp {host}:{port}")
        parts += [f"rtu {p} {self._serial_args['baudrate']}" for p in self._serial]
        return ", ".join(parts) + f", unit {self._unit}"

    async def _close_servers(self) -> None:
        servers, self._servers = self._servers, []
        for srv in servers:
            await srv.shutdown()
        await asyncio.sleep(0)  # let the transports finish closing

    async def _drop(self) -> None:
        for srv in self._servers:
            for conn in list(srv.active_connections.values()):
                if isinstance(srv, ModbusTcpServer):
                    conn.close()
        await asyncio.sleep(0)

    def _power_off(self) -> None:
        t = time.monotonic()
        with self._lock:
            for coil, v in enumerate(self._state):
                if v:
                    self._edges.append((t, coil, False))
            self._state = bytearray(self._ncoils)
            self._context = None  # the next start has a fresh, all-off table
        log.info("simulated I/O module stopped; outputs off")

    def _trace(self, sending: bool, pdu: ModbusPDU) -> ModbusPDU:
        if sending:
            return pdu
        with self._lock:
            self._requests += 1
            silent = self._silent
            fc = pdu.function_code
            if (not silent and self._wd_status == wd.RUNNING and 1 <= fc <= 16
                    and self._wd_mask >> (fc - 1) & 1):
                self._wd_fed = time.monotonic()
        # pymodbus drops a request whose traced PDU is None: no answer, no write.
        return cast(ModbusPDU, None) if silent else pdu

    async def _action(self, fc: int, _start: int, address: int, _count: int,
                      _registers: list[int], values: list[int] | list[bool] | None
                      ) -> ExcCodes | None:
        changed: list[Edge] = []
        with self._lock:
            if self._exception is not None:
                return self._exception
            if fc in (3, 6, 16):
                self._registers(_start, address, _registers, values)
                return None
            self._coil_regs = _registers
            if values is None or fc not in _WRITE_FCS:
                return None
            if self._wd_status == wd.EXPIRED:
                return ExcCodes.DEVICE_FAILURE  # outputs held off until a restart
            t = time.monotonic()
            for i, v in enumerate(values):
                coil, on = address + i, bool(v)
                if self._state[coil] != on:
                    self._state[coil] = on
                    changed.append((t, coil, on))
            self._edges.extend(changed)
        if self._on_edge is not None:
            for edge in changed:
                self._on_edge(*edge)
        return None


    def _registers(self, start: int, address: int, registers: list[int],
                   values: list[int] | list[bool] | None) -> None:
        """The watchdog's holding registers (call with the lock held)."""
        now = time.monotonic()
        for i, v in enumerate(values or []):
            reg = address + i
            if reg == wd.WAGO_TIME:
                self._wd_time = int(v)
            elif reg == wd.WAGO_MASK:
                self._wd_mask = int(v)
            elif reg == wd.WAGO_RESTART and int(v) == 1:
                self._wd_status = wd.STOPPED
                values[i] = 0  # type: ignore[index,call-overload] # a command, not a setting
        if values and self._wd_status == wd.STOPPED and self._wd_time and self._wd_mask:
            self._wd_status, self._wd_fed = wd.RUNNING, now  # writing time and mask arms it
        if values and not self._wd_time:
            self._wd_status = wd.STOPPED
        if start <= wd.WAGO_STATUS < start + len(registers):
            registers[wd.WAGO_STATUS - start] = self._wd_status


async def _cancel_others() -> None:
    me = asyncio.current_task()
    tasks = [t for t in asyncio.all_tasks() if t is not me]
    for t in tasks:
        t.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r} is not HOST:PORT")
    return host or "127.0.0.1", int(port)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m firmware_io.simdevice",
                                 description="Simulated Modbus I/O module for commissioning "
                                             "tests; prints every coil edge.")
    ap.add_argument("--tcp", type=_host_port, help="listen on HOST:PORT (port 0: any free)")
    ap.add_argument("--rtu", action="append", default=[], metavar="PATH",
                    help="serve RTU on this serial port (repeatable)")
    ap.add_argument("--baudrate", type=int, default=115200)
    ap.add_argument("--parity", choices=("N", "E", "O"), default="N")
    ap.add_argument("--stopbits", type=int, choices=(1, 2), default=1)
    ap.add_argument("--unit", type=int, default=1, help="unit (slave) id, default 1")
    ap.add_argument("--coils", type=int, default=4096)
    args = ap.parse_args(argv)
    if args.tcp is None and not args.rtu:
        ap.error("give --tcp HOST:PORT and/or --rtu PATH")
    t0 = time.monotonic()

    def show(t: float, coil: int, on: bool) -> None:
        print(f"{t - t0:10.4f} coil {coil:5d} {'ON ' if on else 'off'}", flush=True)

    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        dev = SimIoDevice(tcp=args.tcp, serial=args.rtu, baudrate=args.baudrate,
                          parity=args.parity, stopbits=args.stopbits, unit_id=args.unit,
                          coils=args.coils, on_edge=show).start()
    except (OSError, ValueError) as exc:
        print(f"simdevice: {exc}", file=sys.stderr)
        return 69
    print(f"simulated I/O module on {dev.describe()}; Ctrl-C to stop", flush=True)
    try:
        done.wait()
    except KeyboardInterrupt:
        pass
    finally:
        dev.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
