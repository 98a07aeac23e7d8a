"""The I/O process: the writer thread in an interpreter of its own, driven over a pipe.

Why not a thread in the daemon: one pure-Python stage busy in the daemon (tracking, labelling)
holds the GIL, and every socket call of the writer then waits for it: pulses went out 20-30 ms
late in tools/bench_io.py, even with a 0.5 ms switch interval. In its own process the writer
only competes for a CPU. And a crash or `kill -9` of the daemon closes the pipe, which this
process answers by writing every coil off, so no pulse outlives the process that asked for it.

Protocol, one JSON object per line. Parent -> child (stdin): first {"config": {...},
"log_level": N}, then {"op": "pulse"|"set"|"all_off"|"health"|"close", ...}. Child -> parent
(its original stdout; fd 1 itself is pointed at stderr so a stray print cannot corrupt it):
{"log": {...}} for every log record, {"id": N, "health": {...}}, and {"closed": {...}} last.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from .config import IoConfig
from .writer import Kind, Writer, set_realtime

if TYPE_CHECKING:
    from .bus import Bus

log = logging.getLogger("vegbot.io")

_STD_ATTRS = set(vars(logging.makeLogRecord({}))) | {"message", "asctime"}
_HEALTH_WAIT_S = 1.0
_RESTART_MIN_S = 0.2
_RESTART_MAX_S = 5.0
_HEALTHY_S = 60.0  # alive this long: the next restart's backoff starts again from the minimum
_HEARTBEAT_S = 2.0
_SILENT_S = 15.0  # a loaded machine can delay a few answers by a second or more
_PARENT_POLL_S = 0.1


# ---- child side ---------------------------------------------------------------------------

class _Forward(logging.Handler):
    def __init__(self, send: Any) -> None:
        super().__init__()
        self._send = send

    def emit(self, record: logging.LogRecord) -> None:
        extra = {k: v for k, v in vars(record).items()
                 if k not in _STD_ATTRS and isinstance(v, str | int | float | bool | None)}
        d = {"name": record.name, "levelno": record.levelno, "levelname": record.levelname,
             "msg": record.getMessage(), "created": record.created, "extra": extra}
        if record.exc_info:
            d["exc_text"] = logging.Formatter().formatException(record.exc_info)
        self._send({"log": d})


def _make_bus(cfg: IoConfig) -> Bus:
    if cfg.backend == "dry-run":
        from .dryrun import DryRunBus

        return DryRunBus()
    from .modbus_bus import open_bus

    return open_bus(cfg)


def _terminate(*_: Any) -> None:
    raise SystemExit(0)


def _watch_parent(ppid: int) -> None:
    """Stop when the daemon dies even if our stdin stays open: a process it forked (a
    multiprocessing "fork" child) inherits the pipe's write end, and then no EOF comes."""

    def watch() -> None:
        while os.getppid() == ppid:
            time.sleep(_PARENT_POLL_S)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="vegbot-io-parent-watch", daemon=True).start()


def child_main() -> int:
    proto = os.fdopen(os.dup(1), "w", buffering=1, encoding="utf-8")
    os.dup2(2, 1)
    lock = threading.Lock()

    def send(obj: dict[str, Any]) -> None:
        try:
            with lock:
                proto.write(json.dumps(obj) + "\n")
        except (OSError, ValueError):
            pass  # the parent is gone; the stop below still writes the coils off

    # Ctrl-C reaches the whole process group: the parent decides; SIGTERM (systemd stopping
    # the unit) means stop now, coils off.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _terminate)
    _watch_parent(os.getppid())
    first = json.loads(sys.stdin.buffer.readline() or b"{}")
    if "config" not in first:
        return 2
    fields: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v
                              for k, v in first["config"].items()}
    cfg = IoConfig(**fields)  # checked by the parent already
    io_log = logging.getLogger("vegbot.io")
    io_log.addHandler(_Forward(send))
    io_log.setLevel(first.get("log_level", logging.INFO))
    io_log.propagate = False
    if cfg.realtime_priority > 0:
        # This whole process is the I/O path (the pipe reader too): all of it, if allowed.
        set_realtime(cfg.realtime_priority)
    writer = Writer(_make_bus(cfg), cfg)
    writer.start()
    try:
        for line in sys.stdin.buffer:
            cmd = json.loads(line)
            op = cmd.get("op")
            if op == "pulse":
                writer.submit(Kind.ON, cmd["t"], cmd["lane"], cmd["until"])
            elif op == "set":
                writer.submit(Kind.ON if cmd["on"] else Kind.SET_OFF, cmd["t"], cmd["lane"])
            elif op == "all_off":
                writer.all_off()
            elif op == "health":
                send({"id": cmd["id"], "health": writer.health()})
            elif op == "close":
                break
    except SystemExit:
        pass
    finally:
        writer.stop(timeout=4 * cfg.timeout_s + 2.0)
        send({"closed": writer.health()})
    return 0


# ---- parent side --------------------------------------------------------------------------

class IoProcess:
    """The parent's handle on the I/O process: send commands, ask health, restart it if it dies.

    Never raises into callers: a command that cannot be delivered is counted and dropped.
    """

    def __init__(self, cfg: IoConfig) -> None:
        self._cfg = cfg
        self._lock = threading.Lock()
        self._ids = itertools.count(1)
        self._replies: dict[int, list[Any]] = {}
        self._closing = False
        self._final: dict[str, Any] | None = None
        self._last: dict[str, Any] = {}
        self._dropped = 0
        self._restarts = 0
        self._proc = self._spawn()
        self._reader = threading.Thread(target=self._read_loop, name="vegbot-io-pipe",
                                        daemon=True)
        self._reader.start()
        self._stop_watch = threading.Event()
        self._watch = threading.Thread(target=self._watch_loop, name="vegbot-io-heartbeat",
                                       daemon=True)
        self._watch.start()

    def _watch_loop(self) -> None:
        """The heartbeat: a health request every _HEARTBEAT_S. A process that answers none for
        _SILENT_S (stopped, deadlocked) is killed, and the read loop restarts it, all off."""
        silent_since: float | None = None
        while not self._stop_watch.wait(_HEARTBEAT_S):
            proc = self._proc
            answered = self.health().get("last_error") != "I/O process not answering"
            now = time.monotonic()
            if answered or proc is not self._proc:
                silent_since = None
                continue
            silent_since = silent_since or now
            if now - silent_since >= _SILENT_S and proc.poll() is None:
                log.error("I/O process %d has not answered for %.0f s; killing it",
                          proc.pid, now - silent_since, extra={"IO_EVENT": "io_process_hung"})
                proc.kill()
                silent_since = None

    def _spawn(self) -> subprocess.Popen[bytes]:
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parent.parent)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        proc = subprocess.Popen([sys.executable, "-m", "firmware_io.ioproc"],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env,
                                close_fds=True)
        assert proc.stdin is not None
        # INFO and up always cross (the parent filters again as its levels are then), so a
        # level raised or lowered after start still works; DEBUG only if asked at start.
        level = min(logging.getLogger("vegbot.io").getEffectiveLevel(), logging.INFO)
        hello = {"config": dataclasses.asdict(self._cfg), "log_level": level}
        proc.stdin.write((json.dumps(hello) + "\n").encode())
        proc.stdin.flush()
        # From here a full pipe (a hung child) must drop a command, not block the caller.
        os.set_blocking(proc.stdin.fileno(), False)
        return proc

    @property
    def pid(self) -> int:
        return self._proc.pid

    def send(self, obj: dict[str, Any]) -> bool:
        data = (json.dumps(obj) + "\n").encode()
        with self._lock:
            stdin = self._proc.stdin
            if self._closing or stdin is None:
                return False
            try:
                # Under PIPE_BUF bytes, so the write is whole or not at all.
                if os.write(stdin.fileno(), data) == len(data):
                    return True
            except (OSError, ValueError):  # ValueError: closed after the process died
                pass
            self._dropped += 1
            return False

    def health(self) -> dict[str, Any]:
        if self._final is not None:
            return dict(self._final)
        rid = next(self._ids)
        slot: list[Any] = [threading.Event(), None]
        self._replies[rid] = slot
        try:
            answered = self.send({"op": "health", "id": rid}) and slot[0].wait(_HEALTH_WAIT_S)
            if answered and slot[1] is not None:  # None: the process died while we asked
                h = dict(slot[1])
                self._last = h
            else:
                h = {**self._last, "connected": False, "writer_alive": False,
                     "last_error": "I/O process not answering"}
        finally:
            self._replies.pop(rid, None)
        h["io_pid"] = self._proc.pid
        h["dropped_commands"] = self._dropped
        h["io_restarts"] = self._restarts
        return h

    def _read_loop(self) -> None:
        backoff = _RESTART_MIN_S
        while True:
            proc = self._proc
            started = time.monotonic()
            assert proc.stdout is not None
            for line in proc.stdout:
                try:
                    self._handle(json.loads(line), proc.pid)
                except (ValueError, KeyError, TypeError):
                    log.error("I/O process %d sent a bad line: %r", proc.pid, line[:200])
            rc = proc.wait()
            proc.stdout.close()
            for slot in list(self._replies.values()):
                slot[0].set()  # its value stays None: the caller reports "not answering"
            with self._lock:
                if self._closing:
                    return
                if proc.stdin is not None:
                    proc.stdin.close()
            if time.monotonic() - started >= _HEALTHY_S:
                backoff = _RESTART_MIN_S  # a crash after a good run is not a crash loop
            log.error("I/O process %d exited unexpectedly (code %s); restarting it in %.1f s; "
                      "a coil it left on is the module watchdog's (%s)", proc.pid, rc, backoff,
                      self._last.get("module_watchdog", "unknown"),
                      extra={"IO_EVENT": "io_process_died"})
            time.sleep(backoff)
            backoff = min(backoff * 2, _RESTART_MAX_S)
            with self._lock:
                if self._closing:
                    return
                self._proc = self._spawn()
                self._restarts += 1

    def _handle(self, msg: dict[str, Any], pid: int) -> None:
        if "log" in msg:
            _reemit(msg["log"], pid)
        elif "health" in msg:
            slot = self._replies.get(msg["id"])
            if slot is not None:
                slot[1] = msg["health"]
                slot[0].set()
        elif "closed" in msg:
            self._final = msg["closed"]

    def close(self, timeout: float) -> None:
        self._stop_watch.set()
        self._watch.join(_HEALTH_WAIT_S + 1)
        with self._lock:
            self._closing = True
            proc = self._proc
        stdin: IO[bytes] | None = proc.stdin
        if stdin is not None:
            try:
                os.set_blocking(stdin.fileno(), True)
                stdin.write(b'{"op": "close"}\n')
                stdin.flush()
            except (OSError, ValueError):
                pass
            with contextlib.suppress(OSError):
                stdin.close()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            log.error("I/O process %d did not stop in %.1f s; killed, coils left to the "
                      "module's watchdog", proc.pid, timeout)
            proc.kill()
            proc.wait()
        self._reader.join(5)
        if self._final is None:
            self._final = {**self._last, "connected": False, "writer_alive": False}


def _reemit(d: dict[str, Any], pid: int) -> None:
    lg = logging.getLogger(d["name"])
    if not lg.isEnabledFor(d["levelno"]):
        return
    created = float(d["created"])
    rec = logging.makeLogRecord({
        **d.get("extra", {}), "name": d["name"], "levelno": d["levelno"],
        "levelname": d["levelname"], "msg": d["msg"], "args": None, "created": created,
        "msecs": (created - int(created)) * 1000, "exc_text": d.get("exc_text"),
        "IO_PID": pid,
    })
    lg.handle(rec)


if __name__ == "__main__":
    sys.exit(child_main())
