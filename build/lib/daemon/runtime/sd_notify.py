"""sd_notify(3) without libsystemd: one datagram per message to $NOTIFY_SOCKET.

Outside systemd (no $NOTIFY_SOCKET) every call is a no-op, so the daemon runs the same from a
terminal. A send that fails is logged once and otherwise ignored: a lost notification must never
take the daemon down (systemd's own timeouts handle a daemon that really is silent)."""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Mapping

log = logging.getLogger("vegbot.service")


def socket_address(value: str) -> str | bytes:
    """$NOTIFY_SOCKET as an address for socket.sendto: a leading '@' is the abstract namespace."""
    if value.startswith("@"):
        return b"\0" + value[1:].encode()
    return value


def watchdog_interval(env: Mapping[str, str] | None = None) -> float | None:
    """Seconds between WATCHDOG=1 pings (half of $WATCHDOG_USEC, as sd_watchdog_enabled(3)
    advises), or None when no watchdog is asked of this process."""
    env = os.environ if env is None else env
    try:
        usec = int(env.get("WATCHDOG_USEC", ""))
    except ValueError:
        return None
    pid = env.get("WATCHDOG_PID")
    if usec <= 0 or (pid and pid != str(os.getpid())):
        return None  # a watchdog meant for another process (we were forked or exec'd into)
    return usec / 2e6


class Notifier:
    def __init__(self, env: Mapping[str, str] | None = None) -> None:
        env = os.environ if env is None else env
        value = env.get("NOTIFY_SOCKET", "")
        self.enabled = bool(value)
        self._address = socket_address(value) if value else ""
        self._sock: socket.socket | None = None
        self._warned = False
        if self.enabled:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)

    def notify(self, *assignments: str) -> bool:
        """Send e.g. notify("READY=1", "STATUS=running"); True if it went out."""
        if self._sock is None:
            return False
        message = "\n".join(assignments).encode()
        try:
            self._sock.sendto(message, self._address)
            return True
        except OSError as e:
            if not self._warned:
                log.warning("NOTIFY_SOCKET %s: cannot notify systemd: %s", self._address, e)
                self._warned = True
            return False

    def ready(self, status: str) -> None:
        self.notify("READY=1", f"STATUS={status}", f"MAINPID={os.getpid()}")

    def status(self, status: str) -> None:
        self.notify(f"STATUS={status}")

    def watchdog(self) -> None:
        self.notify("WATCHDOG=1")

    def stopping(self, status: str) -> None:
        self.notify("STOPPING=1", f"STATUS={status}")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
