"""sd_notify over a real AF_UNIX datagram socket: filesystem and abstract ('@') addresses."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

from daemon.runtime.sd_notify import Notifier, socket_address, watchdog_interval
from tests.notify_listener import NotifyListener


def test_path_socket_receives_each_message(tmp_path: Path) -> None:
    path = str(tmp_path / "notify")
    listener = NotifyListener(path)
    try:
        n = Notifier({"NOTIFY_SOCKET": path})
        n.ready("starting")
        n.watchdog()
        n.stopping("bye")
        n.close()
        assert listener.wait_for("STOPPING=1", 2.0)
        lines = [m for _, m in listener.messages]
        assert lines[:2] == ["READY=1", "STATUS=starting"]
        assert f"MAINPID={os.getpid()}" in lines
        assert "WATCHDOG=1" in lines and "STATUS=bye" in lines
    finally:
        listener.close()


def test_abstract_socket() -> None:
    name = f"@vegbot-test-{uuid.uuid4().hex}"
    assert socket_address(name) == b"\0" + name[1:].encode()
    listener = NotifyListener(socket_address(name))
    try:
        n = Notifier({"NOTIFY_SOCKET": name})
        assert n.notify("STATUS=abstract")
        assert listener.wait_for("STATUS=abstract", 2.0)
        n.close()
    finally:
        listener.close()


def test_no_socket_is_a_quiet_no_op(tmp_path: Path) -> None:
    assert not Notifier({}).enabled
    assert not Notifier({}).notify("READY=1")
    # systemd gone (socket removed): the send fails, the daemon carries on.
    gone = Notifier({"NOTIFY_SOCKET": str(tmp_path / "nobody-listens")})
    assert gone.enabled and not gone.notify("READY=1") and not gone.notify("WATCHDOG=1")
    gone.close()


def test_watchdog_interval_is_half_the_timeout_and_only_for_us() -> None:
    assert watchdog_interval({"WATCHDOG_USEC": "10000000"}) == 5.0
    assert watchdog_interval({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}) == 1.0
    assert watchdog_interval({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"}) is None
    assert watchdog_interval({}) is None
    assert watchdog_interval({"WATCHDOG_USEC": "soon"}) is None
    assert watchdog_interval({"WATCHDOG_USEC": "0"}) is None
