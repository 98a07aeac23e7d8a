"""The one thread that owns the bus: a deadline queue of coil edges, and the safety rules.

Callers only put edges in the queue. Every off-edge is queued together with its on-edge, so it
is written at its time whether or not the caller (camera, learner, scheduler) is still alive.
The same thread forces a lane off at its on-time cap or duty cap, writes every coil off at
start, at stop and after any fault, and reconnects with backoff. Nothing it does raises into
a caller.

Times are seconds on the writer's clock, time.monotonic() unless another is injected (tests
drive a manual clock, so their timing checks do not depend on how busy the machine is): `t` is
when the module should see the edge; the write goes out half a measured round trip earlier.
"""

from __future__ import annotations

import enum
import heapq
import itertools
import logging
import math
import os
import statistics
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from . import watchdog
from .bus import EXCEPTION_NAMES, Bus, DeviceException, LinkError
from .config import IoConfig
from .duty import DutyMeter
from .linkstate import LinkMonitor

log = logging.getLogger("vegbot.io.writer")
safety_log = logging.getLogger("vegbot.io.safety")


class Kind(enum.Enum):
    ON = "on"  # pulse or set(on): turn on, stay on until `until`
    OFF = "off"  # end of a pulse: off unless a later pulse extended the lane
    SET_OFF = "set_off"  # set(off): off now, whatever is pending
    LIMIT = "limit"  # the safety cap of one on-episode
    ALL_OFF = "all_off"


@dataclass(order=True)
class Event:
    t: float
    seq: int
    kind: Kind = field(compare=False)
    lane: int = field(compare=False, default=-1)
    until: float = field(compare=False, default=math.inf)
    episode: int = field(compare=False, default=0)
    reason: str = field(compare=False, default="")
    cancelled: bool = field(compare=False, default=False)


class _Lane:
    def __init__(self, index: int, coil: int, name: str, cfg: IoConfig) -> None:
        self.index = index
        self.coil = coil
        self.name = name
        self.on: bool | None = None  # None: unknown until an off-write is confirmed
        self.until = 0.0
        self.since = 0.0
        self.episode = 0
        self.limit: Event | None = None
        self.duty = DutyMeter(cfg.max_duty, cfg.duty_window_s)

    def label(self) -> str:
        return f"{self.name} (coil {self.coil})"


# Half the round trip is the one-way delay the module sees; never lead by more than this.
_MAX_LEAD_S = 0.010
_MIN_RTT_SAMPLES = 8
_KEEPALIVE_SLACK_S = 0.05


class Writer:
    def __init__(self, bus: Bus, cfg: IoConfig,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._bus = bus
        self._cfg = cfg
        self._clock = clock
        self._woken = False  # the clock was moved (wake()): the queue must be looked at again
        self._cond = threading.Condition()
        self._heap: list[Event] = []
        self._seq = itertools.count()
        self._stopping = False
        self._lanes = [
            _Lane(i, coil, cfg.lane_name(i), cfg) for i, coil in enumerate(cfg.lanes)
        ]
        self._link = LinkMonitor(bus.name, cfg.reconnect_min_ms / 1000,
                                 cfg.reconnect_max_ms / 1000)
        self._connected = False
        self._recover_at: float | None = None
        self._last_io = 0.0  # last answered request, for the keepalive
        self._rtts: deque[float] = deque(maxlen=64)
        self._lead = 0.0
        self._busy = False
        # Did we write a coil on that no confirmed off-write has covered since? Decides how
        # loud an unconfirmed stop is.
        self._maybe_on = False
        self._ready = threading.Event()
        self._stats = dict.fromkeys(
            ("writes", "failed_writes", "exception_replies", "pulses", "late_skipped",
             "duty_limited", "forced_off", "stop_all_off_confirmed"), 0)
        self._last_error: str | None = None
        self._watchdog = "off" if cfg.watchdog == "none" else "not armed yet"
        self._last_exception: dict[str, Any] | None = None
        self._thread = threading.Thread(target=self._run, name="vegbot-io-writer", daemon=True)

    # ---- called from any thread -------------------------------------------------------

    def start(self) -> None:
        self._thread.start()

    def submit(self, kind: Kind, t: float, lane: int = -1, until: float = math.inf) -> bool:
        with self._cond:
            if self._stopping:
                return False
            if kind is Kind.ON:
                self._stats["pulses"] += 1
            self._push(Event(t, next(self._seq), kind, lane, until))
            self._cond.notify()
            return True

    def all_off(self) -> bool:
        """Drop everything pending and write every lane off, first thing."""
        with self._cond:
            if self._stopping:
                return False
            self._heap.clear()
            self._push(Event(-math.inf, next(self._seq), Kind.ALL_OFF))
            self._cond.notify()
            return True

    def stop(self, timeout: float) -> bool:
        """Write every lane off, close the bus, end the thread. True if it ended in time."""
        with self._cond:
            self._stopping = True
            self._cond.notify()
        if self._thread.is_alive():
            self._thread.join(timeout)
        return not self._thread.is_alive()

    def wait_ready(self, timeout: float) -> bool:
        """Wait for the first connect + all-off; True if it succeeded."""
        self._ready.wait(timeout)
        with self._cond:
            return self._connected and not self._link.in_outage

    def wait_idle(self, timeout: float) -> bool:
        """Wait until nothing is queued (but stale caps) and no write is under way."""
        deadline = time.monotonic() + timeout  # real time: how long the caller will wait
        with self._cond:
            while not self._idle():
                left = deadline - time.monotonic()
                if left <= 0 or not self._thread.is_alive():
                    return False
                self._cond.wait(min(left, 0.05))
            return True

    def wake(self) -> None:
        """Look at the queue again now: the clock was moved (an injected, manual clock)."""
        with self._cond:
            self._woken = True
            self._cond.notify_all()

    def wait_settled(self, timeout: float) -> bool:
        """Wait until nothing is due at the clock's present time and no write is under way:
        with a manual clock, everything up to now has then been written."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._busy or self._woken or self._wake_at() <= self._clock():
                left = deadline - time.monotonic()
                if left <= 0 or not self._thread.is_alive():
                    return False
                self._cond.wait(min(left, 0.05))
            return True

    def _idle(self) -> bool:
        return not self._busy and not any(not e.cancelled and e.kind is not Kind.LIMIT
                                          for e in self._heap)

    def health(self) -> dict[str, Any]:
        with self._cond:
            rtts = sorted(self._rtts)
            return {
                "backend": self._cfg.backend,
                "target": self._bus.name,
                "connected": self._connected and not self._link.in_outage,
                "ready": self._ready.is_set(),
                "idle": self._idle(),
                "writer_alive": self._thread.is_alive(),
                "outages": self._link.outages,
                "in_outage": self._link.in_outage,
                "refusing": self._link.refusing,
                **self._stats,
                "last_error": self._last_error,
                "module_watchdog": self._watchdog,
                "last_exception": dict(self._last_exception) if self._last_exception else None,
                "round_trip_ms": rtts[len(rtts) // 2] * 1000 if rtts else None,
                "round_trip_max_ms": rtts[-1] * 1000 if rtts else None,
                "lead_ms": self._lead * 1000,
                "queued": sum(1 for e in self._heap if not e.cancelled),
                "lanes": [{"lane": ln.index, "coil": ln.coil, "on": ln.on} for ln in self._lanes],
            }

    # ---- the writer thread ------------------------------------------------------------

    def _push(self, ev: Event) -> None:
        heapq.heappush(self._heap, ev)

    def _run(self) -> None:
        try:
            self._raise_priority()
            self._recover()
            self._ready.set()
            while (due := self._next_due()) is not None:
                self._service(due)
        except BaseException:  # noqa: BLE001 - last resort: say so, then still try all-off
            log.critical("I/O writer thread failed; writing all coils off", exc_info=True)
        finally:
            self._ready.set()
            self._shutdown()

    def _raise_priority(self) -> None:
        prio = self._cfg.realtime_priority
        if prio <= 0:
            return
        error = set_realtime(prio)
        if error:
            log.warning("I/O writer runs without real-time priority %d: %s", prio, error,
                        extra={"IO_EVENT": "no_realtime"})
        else:
            log.info("I/O writer at real-time priority SCHED_FIFO %d", prio)

    def _next_due(self) -> list[Event] | None:
        with self._cond:
            while True:
                if self._stopping:
                    return None
                self._woken = False
                now = self._clock()
                wake = self._wake_at()
                if wake <= now:
                    break
                self._busy = False
                self._cond.notify_all()  # wait_idle / wait_settled callers
                self._cond.wait(None if wake == math.inf else wake - now)
            self._busy = True
            due = []
            while self._heap and self._heap[0].t - self._lead <= now:
                ev = heapq.heappop(self._heap)
                if not ev.cancelled:
                    due.append(ev)
            return due

    def _wake_at(self) -> float:
        """When the writer next has something to do (call with the lock held)."""
        wake = math.inf
        if self._heap:
            wake = self._heap[0].t - self._lead
        if self._recover_at is not None:
            wake = min(wake, self._recover_at)
        if (ka := self._keepalive_at()) is not None:
            wake = min(wake, ka)
        return wake

    def _keepalive_at(self) -> float | None:
        ka = self._cfg.keepalive_ms / 1000
        if ka <= 0 or not self._connected or self._recover_at is not None:
            return None
        at = self._last_io + ka
        # An edge due soon will do as the keepalive; a read now could only delay it.
        if self._heap and self._heap[0].t - self._lead < at + _KEEPALIVE_SLACK_S:
            return None
        return at

    def _service(self, due: list[Event]) -> None:
        now = self._clock()
        if self._recover_at is not None and self._recover_at <= now:
            self._guarded(self._recover)
        elif not due and (ka := self._keepalive_at()) is not None and ka <= now:
            self._guarded(self._keepalive)
        for ev in due:
            self._guarded(self._handle, ev)

    def _keepalive(self) -> None:
        try:
            self._bus.read_coils(self._lanes[0].coil, 1)
        except DeviceException as exc:
            # The link works; a module that refuses reads still refuses nothing we write.
            self._last_io = self._clock()
            with self._cond:
                self._stats["exception_replies"] += 1
                self._last_error = f"keepalive: {exc}"
        except LinkError as exc:
            self._link_down(str(exc), failed_write=False)
        else:
            self._last_io = self._clock()

    def _guarded(self, fn: Any, *args: Any) -> None:
        try:
            fn(*args)
        except Exception as exc:  # noqa: BLE001 - a bug here must not stop the off-writes
            log.exception("I/O writer: unexpected error")
            self._link_down(f"unexpected {type(exc).__name__}: {exc}")

    def _handle(self, ev: Event) -> None:
        if ev.kind is Kind.ALL_OFF:
            self._write_off(self._lanes, "all off")
            return
        lane = self._lanes[ev.lane]
        if ev.kind is Kind.ON:
            self._turn_on(lane, ev)
        elif ev.kind is Kind.OFF:
            # A later pulse on the same lane moved its end; that pulse's OFF will come.
            if lane.on is False or (lane.on and lane.until > ev.t):
                return
            self._write_off([lane], "pulse end")
        elif ev.kind is Kind.SET_OFF:
            self._write_off([lane], "set off")
        elif ev.kind is Kind.LIMIT and lane.on and lane.episode == ev.episode:
            held = (self._clock() + self._lead - lane.since) * 1000
            with self._cond:
                self._stats["forced_off"] += 1
            safety_log.warning(
                "%s forced off after %.0f ms: %s", lane.label(), held, ev.reason,
                extra={"LANE": lane.index, "COIL": lane.coil, "IO_EVENT": "forced_off",
                       "IO_REASON": ev.reason},
            )
            self._write_off([lane], "forced off")

    def _turn_on(self, lane: _Lane, ev: Event) -> None:
        edge = max(ev.t, self._clock() + self._lead)  # when the module will see it
        if edge >= ev.until:
            # The object has passed the jet; firing now would hit whatever follows it.
            with self._cond:
                self._stats["late_skipped"] += 1
            log.warning("%s pulse skipped: %.1f ms late", lane.label(), (edge - ev.t) * 1000,
                        extra={"LANE": lane.index, "COIL": lane.coil, "IO_EVENT": "late"})
            return
        if lane.on:
            lane.until = max(lane.until, ev.until)
            self._schedule_off(lane, ev.until)
            return
        left = lane.duty.remaining(edge)
        if left <= 0:
            with self._cond:
                self._stats["duty_limited"] += 1
            safety_log.warning(
                "%s pulse refused: duty cap %.0f %% of %g s used up", lane.label(),
                self._cfg.max_duty * 100, self._cfg.duty_window_s,
                extra={"LANE": lane.index, "COIL": lane.coil, "IO_EVENT": "duty_limited"})
            return
        self._maybe_on = True  # before the write: a timed-out write may still have landed
        if not self._write([lane], True):
            return
        lane.on, lane.since, lane.until = True, edge, ev.until
        lane.episode += 1
        lane.duty.turned_on(edge)
        max_on = self._cfg.max_on_ms / 1000
        cap, reason = (max_on, f"max_on_ms {self._cfg.max_on_ms:g}") if max_on <= left else (
            left, f"duty cap {self._cfg.max_duty * 100:.0f} % of {self._cfg.duty_window_s:g} s")
        # The pulse's own OFF first: at a tie it wins, and a pulse exactly as long as its cap
        # ends normally instead of being "forced".
        self._schedule_off(lane, ev.until)
        with self._cond:
            lane.limit = Event(edge + cap, next(self._seq), Kind.LIMIT, lane.index,
                               episode=lane.episode, reason=reason)
            self._push(lane.limit)

    def _schedule_off(self, lane: _Lane, t: float) -> None:
        if t != math.inf:
            with self._cond:
                self._push(Event(t, next(self._seq), Kind.OFF, lane.index))

    def _write_off(self, lanes: Sequence[_Lane], why: str) -> bool:
        ok = self._write(lanes, False)
        if ok:
            now = self._clock() + self._lead
            for lane in lanes:
                self._mark_off(lane, now)
            if all(ln.on is False for ln in self._lanes):
                self._maybe_on = False
        return ok

    def _mark_off(self, lane: _Lane, now: float) -> None:
        lane.on = False
        lane.until = 0.0
        lane.duty.turned_off(now)
        if lane.limit is not None:
            lane.limit.cancelled = True
            lane.limit = None

    def _write(self, lanes: Sequence[_Lane], value: bool) -> bool:
        """Write lanes' coils; on failure count it, mark the lanes unknown, plan recovery."""
        if not self._connected:
            with self._cond:
                self._stats["failed_writes"] += 1
            for lane in lanes:
                lane.on = None
            return False
        try:
            for start, values in _runs(sorted(ln.coil for ln in lanes), value):
                t0 = time.perf_counter()
                if len(values) == 1:
                    self._bus.write_coil(start, value)
                else:
                    self._bus.write_coils(start, values)
                self._record_rtt(time.perf_counter() - t0)
        except DeviceException as exc:
            self._refused(lanes, exc)
            return False
        except LinkError as exc:
            self._link_down(str(exc))
            return False
        self._link.accepted(self._clock())
        return True

    def _record_rtt(self, rtt: float) -> None:
        self._last_io = self._clock()
        with self._cond:
            self._stats["writes"] += 1
            self._rtts.append(rtt)
            if len(self._rtts) >= _MIN_RTT_SAMPLES:
                half = statistics.median(self._rtts) / 2
                self._lead = min(half, _MAX_LEAD_S, self._cfg.timeout_s / 2)

    def _refused(self, lanes: Sequence[_Lane], exc: DeviceException) -> None:
        now = self._clock()
        for lane in lanes:
            lane.on = None  # the write may not have happened: confirm these off later
        retry = self._link.refused(now, str(exc))
        with self._cond:
            self._stats["failed_writes"] += 1
            self._stats["exception_replies"] += 1
            self._last_error = str(exc)
            self._last_exception = {"code": exc.code, "name": EXCEPTION_NAMES.get(exc.code, "?"),
                                    "function": exc.function, "coil": exc.address}
            self._recover_at = retry if self._recover_at is None else min(self._recover_at, retry)

    def _link_down(self, error: str, *, failed_write: bool = True) -> None:
        now = self._clock()
        self._bus.close()
        for lane in self._lanes:
            if lane.on:
                lane.duty.turned_off(now)
            lane.on = None
            lane.until = 0.0
            if lane.limit is not None:
                lane.limit.cancelled = True
                lane.limit = None
        retry = self._link.link_failed(now, error)
        with self._cond:
            self._connected = False
            self._stats["failed_writes"] += int(failed_write)
            self._last_error = error
            self._recover_at = retry

    def _recover(self) -> None:
        """Connect if needed, then confirm every lane in doubt is off."""
        with self._cond:
            self._recover_at = None
        if not self._connected:
            try:
                self._bus.connect()
            except LinkError as exc:
                self._link_down(str(exc), failed_write=False)
                return
            with self._cond:
                self._connected = True
        if self._cfg.watchdog != "none" and not self._arm_watchdog():
            return
        doubt = [lane for lane in self._lanes if lane.on is None]
        if doubt and not self._write_off(doubt, "recovery"):
            return
        first = not self._ready.is_set()
        self._link.link_ok(self._clock())
        if first:
            log.info("I/O ready on %s: %d lanes written off", self._bus.name, len(doubt),
                     extra={"IO_TARGET": self._bus.name, "IO_EVENT": "ready"})

    def _arm_watchdog(self) -> bool:
        """Arm and check the module's watchdog; False if the link failed meanwhile. A module
        that refuses is logged at ERROR (its coils then rely on the host alone) and the writer
        goes on: refusing to work would not make a coil safer."""
        try:
            armed = watchdog.arm(self._bus, self._cfg)
        except LinkError as exc:
            self._link_down(str(exc), failed_write=False)
            return False
        except (DeviceException, watchdog.WatchdogError) as exc:
            if self._watchdog != f"failed: {exc}":
                log.error("module watchdog not armed, a dead host could leave a coil on: %s",
                          exc, extra={"IO_EVENT": "watchdog_failed"})
            with self._cond:
                self._watchdog = f"failed: {exc}"
            return True
        if self._watchdog != armed:
            log.info("module watchdog armed on %s: %s", self._bus.name, armed,
                     extra={"IO_EVENT": "watchdog_armed"})
        with self._cond:
            self._watchdog = armed
        return True

    def _shutdown(self) -> None:
        with self._cond:
            self._heap.clear()
        try:
            if not self._connected:
                self._bus.connect()
                self._connected = True
            self._write_all_off_once()
        except Exception as exc:  # noqa: BLE001 - stop must finish; say what is unknown
            # Loud only if a coil we turned on may still be on; otherwise nothing changed.
            level = logging.ERROR if self._maybe_on else logging.WARNING
            log.log(level, "I/O stop: could not confirm coils off (%s); the module's own "
                    "watchdog must switch them off", exc, extra={"IO_EVENT": "stop_unconfirmed"})
        finally:
            self._bus.close()
            with self._cond:
                self._connected = False
                self._busy = False
                self._cond.notify_all()

    def _write_all_off_once(self) -> None:
        for start, values in _runs(sorted(ln.coil for ln in self._lanes), False):
            if len(values) == 1:
                self._bus.write_coil(start, False)
            else:
                self._bus.write_coils(start, values)
        now = self._clock()
        for lane in self._lanes:
            self._mark_off(lane, now)
        with self._cond:
            self._stats["stop_all_off_confirmed"] += 1
        log.info("I/O stopped on %s: all coils off", self._bus.name,
                 extra={"IO_TARGET": self._bus.name, "IO_EVENT": "stopped"})


def set_realtime(prio: int) -> str | None:
    """SCHED_FIFO at `prio` for the calling thread (pid 0 is the thread on Linux; threads it
    starts inherit it). Returns why not, or None."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    except (OSError, AttributeError) as exc:
        return str(exc)
    return None


def _runs(coils: Sequence[int], value: bool) -> list[tuple[int, list[bool]]]:
    """Group sorted coil addresses into consecutive runs, one request each."""
    runs: list[tuple[int, list[bool]]] = []
    for c in coils:
        if runs and runs[-1][0] + len(runs[-1][1]) == c:
            runs[-1][1].append(value)
        else:
            runs.append((c, [value]))
    return runs
